"""The conducted beat of a metre, shared by tools/music21_scores.py and tools/retime_scores.py."""


def beat_quarters(numerator, denominator):
    """Quarter notes per conducted beat: compound metres (6/8, 9/8, 12/8) are beaten in dotted
    quarters, the others in their denominator's notes."""
    if numerator in (6, 9, 12) and denominator == 8:
        return 1.5
    return 4.0 / denominator
