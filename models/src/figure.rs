//! What the project's PNG figures share: plotters' font, DejaVu Sans, bundled
//! (`models/assets/fonts`, its licence beside it) so that a figure draws the same on every
//! machine and needs no system fonts, and the writer of RGB images as PNG.

use std::path::Path;
use std::sync::OnceLock;

/// The font family figures name (the bundled DejaVu Sans, once [`register_font`] ran).
pub const FONT: &str = "sans-serif";

/// Gives plotters the bundled font as [`FONT`]; the first call registers it.
pub fn register_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            const DEJAVU_SANS: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
            plotters::style::register_font(FONT, plotters::style::FontStyle::Normal, DEJAVU_SANS)
                .map_err(|_| "the bundled DejaVu Sans is not a font".to_string())
        })
        .clone()
}

/// Writes `rgb` (`width × height × 3` bytes, row after row, 8 bits per channel) to `path` as PNG.
pub fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> std::io::Result<()> {
    let file = std::fs::File::create(path)?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let io = |e: png::EncodingError| std::io::Error::other(e.to_string());
    let mut writer = encoder.write_header().map_err(io)?;
    writer.write_image_data(rgb).map_err(io)?;
    writer.finish().map_err(io)
}
