//! The files of one MJCF model: the main file and those it `<include>`s, each read and parsed
//! once, and the children of an element with every `<include>` replaced by the elements of the
//! file it names (as MuJoCo does, paths relative to the main file's folder).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use roxmltree::{Document, Node};

use crate::error::{DescriptionError, element_error};

/// The texts of the model's files, read before any is kept parsed (the parsed documents borrow
/// them).
pub(super) struct Files {
    /// (path as named in errors, text); the main file first.
    texts: Vec<(PathBuf, String)>,
    /// (file, byte offset of an `<include>` element) → the file it includes.
    includes: HashMap<(usize, usize), usize>,
}

fn xml_error(path: &Path, e: roxmltree::Error) -> DescriptionError {
    DescriptionError::Xml {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

impl Files {
    /// Reads `text` (named `path`) and, transitively, every file it includes.
    pub(super) fn read(text: &str, path: &Path) -> Result<Self, DescriptionError> {
        let folder = path.parent().unwrap_or(Path::new("")).to_path_buf();
        let mut files = Self {
            texts: vec![(path.to_path_buf(), text.to_string())],
            includes: HashMap::new(),
        };
        let mut next = 0;
        while next < files.texts.len() {
            let mut found = Vec::new();
            {
                let (path, text) = &files.texts[next];
                let doc = Document::parse(text).map_err(|e| xml_error(path, e))?;
                if next > 0 && !doc.root_element().has_tag_name("mujoco") {
                    return Err(element_error(
                        path,
                        doc.root_element(),
                        "an included file's root element is <mujoco>",
                    ));
                }
                for include in doc.descendants().filter(|n| n.has_tag_name("include")) {
                    let Some(name) = include.attribute("file") else {
                        return Err(element_error(
                            path,
                            include,
                            "the file attribute is missing",
                        ));
                    };
                    let target = folder.join(name);
                    if files.texts.iter().any(|(p, _)| *p == target)
                        || found.iter().any(|(_, p, _)| *p == target)
                    {
                        return Err(element_error(
                            path,
                            include,
                            format!(
                                "{} is included twice (or includes itself)",
                                target.display()
                            ),
                        ));
                    }
                    let included = std::fs::read_to_string(&target).map_err(|e| {
                        element_error(
                            path,
                            include,
                            format!("cannot read {}: {e}", target.display()),
                        )
                    })?;
                    found.push((include.range().start, target, included));
                }
            }
            for (offset, target, included) in found {
                files.includes.insert((next, offset), files.texts.len());
                files.texts.push((target, included));
            }
            next += 1;
        }
        Ok(files)
    }

    /// Every file parsed, the main file first.
    pub(super) fn parse(&self) -> Result<Tree<'_>, DescriptionError> {
        let docs = self
            .texts
            .iter()
            .map(|(path, text)| Document::parse(text).map_err(|e| xml_error(path, e)))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Tree { files: self, docs })
    }
}

/// The parsed files of one model.
pub(super) struct Tree<'t> {
    files: &'t Files,
    docs: Vec<Document<'t>>,
}

impl<'t> Tree<'t> {
    /// The main file's root element.
    pub(super) fn root(&self) -> Node<'_, 't> {
        self.docs[0].root_element()
    }

    fn file_of(&self, node: Node<'_, '_>) -> usize {
        self.docs
            .iter()
            .position(|d| std::ptr::eq(d, node.document()))
            .unwrap_or(0)
    }

    /// An error at `node`, naming its file, line and column.
    pub(super) fn error(&self, node: Node<'_, '_>, message: impl Into<String>) -> DescriptionError {
        element_error(&self.files.texts[self.file_of(node)].0, node, message)
    }

    /// The element children of `node`, each `<include>` replaced by the children of the
    /// included file's root.
    pub(super) fn children<'a>(&'a self, node: Node<'a, 't>) -> Vec<Node<'a, 't>> {
        let mut out = Vec::new();
        self.expand(node, &mut out);
        out
    }

    fn expand<'a>(&'a self, node: Node<'a, 't>, out: &mut Vec<Node<'a, 't>>) {
        let file = self.file_of(node);
        for child in node.children().filter(Node::is_element) {
            if child.has_tag_name("include") {
                if let Some(&included) = self.files.includes.get(&(file, child.range().start)) {
                    self.expand(self.docs[included].root_element(), out);
                }
            } else {
                out.push(child);
            }
        }
    }
}
