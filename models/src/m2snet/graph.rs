//! The skeleton graph of the 13 keypoints that the ST-GCN convolves over.

use firmware_shared::KEYPOINT_COUNT;

/// The bones of the official graph (COCO indices): the head, a "neck" from the nose to both
/// shoulders, the arms, and the outline of the trunk.
pub const BONES: [(usize, usize); 14] = [
    (0, 1),
    (0, 2),
    (1, 3),
    (2, 4),
    (0, 5),
    (0, 6),
    (5, 6),
    (5, 7),
    (7, 9),
    (6, 8),
    (8, 10),
    (11, 12),
    (5, 11),
    (6, 12),
];

/// The normalised adjacency `A D⁻¹` of the graph with self-loops (the ST-GCN's "uniform"
/// partition, one hop): `A[i][j]` = 1 / degree(j) when `i` and `j` are joined or equal.
pub fn normalized_adjacency() -> [[f32; KEYPOINT_COUNT]; KEYPOINT_COUNT] {
    let mut joined = [[false; KEYPOINT_COUNT]; KEYPOINT_COUNT];
    for (i, row) in joined.iter_mut().enumerate() {
        row[i] = true;
    }
    for (a, b) in BONES {
        joined[a][b] = true;
        joined[b][a] = true;
    }
    let degree: Vec<usize> = (0..KEYPOINT_COUNT)
        .map(|j| (0..KEYPOINT_COUNT).filter(|&i| joined[i][j]).count())
        .collect();
    let mut a = [[0.0; KEYPOINT_COUNT]; KEYPOINT_COUNT];
    for i in 0..KEYPOINT_COUNT {
        for j in 0..KEYPOINT_COUNT {
            if joined[i][j] {
                a[i][j] = 1.0 / degree[j] as f32;
            }
        }
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_sum_to_one_and_the_nose_has_five_neighbours() {
        let a = normalized_adjacency();
        for j in 0..KEYPOINT_COUNT {
            let sum: f32 = a.iter().map(|row| row[j]).sum();
            assert!((sum - 1.0).abs() < 1e-6);
        }
        // Nose: itself, both eyes, both shoulders.
        assert!((a[0][0] - 0.2).abs() < 1e-7);
        // Left wrist: itself and the left elbow.
        assert!((a[7][9] - 0.5).abs() < 1e-7);
    }
}
