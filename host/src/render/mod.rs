//! `conductor render`: a recording as a page to watch ([`page`]) and a beat-alignment plot
//! ([`plot`]), from the files `conductor conduct --record` wrote ([`recording`]).

pub mod page;
pub mod plot;
pub mod recording;

use std::path::{Path, PathBuf};

pub use recording::{RecordingData, RenderError};

/// What [`render`] wrote.
#[derive(Debug)]
pub struct Rendered {
    /// The page.
    pub page: PathBuf,
    /// The beat plot (`beats.png` beside the page), when the beats are known.
    pub plot: Option<PathBuf>,
}

/// Renders the recording in `dir` to `page_path`, and its beat plot beside it.
pub fn render(dir: &Path, page_path: &Path) -> Result<Rendered, RenderError> {
    let data = RecordingData::read(dir)?;
    std::fs::write(page_path, page::page(&data)).map_err(|source| RenderError::Io {
        path: page_path.to_path_buf(),
        source,
    })?;
    let plot = match &data.beats {
        Some(_) => {
            let path = page_path.with_file_name("beats.png");
            plot::write_plot(&data, &path)?;
            Some(path)
        }
        None => None,
    };
    Ok(Rendered {
        page: page_path.to_path_buf(),
        plot,
    })
}
