//! MJCF `<default>` classes: nested classes inherit their parent's values; an element takes an
//! attribute it does not write from its `class`, else from the nearest enclosing body's or
//! frame's `childclass`, else from the top class, `main`.

use std::collections::HashMap;

use roxmltree::Node;

use super::files::Tree;
use crate::error::DescriptionError;

/// A class's index; [`MAIN`] is the top `<default>`.
pub(super) type Class = usize;

/// The class every element without another one uses.
pub(super) const MAIN: Class = 0;

struct ClassDefaults<'a, 't> {
    parent: Option<Class>,
    /// One element per tag: the default `<joint>`, `<geom>`, `<position>`, ...
    elements: Vec<Node<'a, 't>>,
}

/// Every class of a model.
pub(super) struct Defaults<'a, 't> {
    classes: Vec<ClassDefaults<'a, 't>>,
    by_name: HashMap<&'a str, Class>,
}

impl<'a, 't> Defaults<'a, 't> {
    /// The classes of every top-level `<default>` of `tree` (with its includes).
    pub(super) fn read(tree: &'a Tree<'t>) -> Result<Self, DescriptionError> {
        let mut defaults = Self {
            classes: vec![ClassDefaults {
                parent: None,
                elements: Vec::new(),
            }],
            by_name: HashMap::from([("main", MAIN)]),
        };
        for section in tree.children(tree.root()) {
            if section.has_tag_name("default") {
                if let Some(name) = section.attribute("class")
                    && name != "main"
                {
                    return Err(tree.error(
                        section,
                        format!("the top <default> is class \"main\", not \"{name}\""),
                    ));
                }
                defaults.class(tree, section, MAIN)?;
            }
        }
        Ok(defaults)
    }

    /// Reads the contents of the `<default>` `node` into `class`.
    fn class(
        &mut self,
        tree: &'a Tree<'t>,
        node: Node<'a, 't>,
        class: Class,
    ) -> Result<(), DescriptionError> {
        for child in tree.children(node) {
            if child.has_tag_name("default") {
                let Some(name) = child.attribute("class") else {
                    return Err(tree.error(child, "a nested <default> needs a class name"));
                };
                if self.by_name.contains_key(name) {
                    return Err(tree.error(child, format!("class \"{name}\" is defined twice")));
                }
                let index = self.classes.len();
                self.classes.push(ClassDefaults {
                    parent: Some(class),
                    elements: Vec::new(),
                });
                self.by_name.insert(name, index);
                self.class(tree, child, index)?;
            } else {
                let tag = child.tag_name().name();
                let elements = &mut self.classes[class].elements;
                if elements.iter().any(|e| e.tag_name().name() == tag) {
                    return Err(tree.error(child, format!("<{tag}> given twice in one class")));
                }
                elements.push(child);
            }
        }
        Ok(())
    }

    /// The class `node` names in `attribute` (`class` or `childclass`), or `inherited`.
    pub(super) fn class_of(
        &self,
        tree: &Tree<'_>,
        node: Node<'_, '_>,
        attribute: &str,
        inherited: Class,
    ) -> Result<Class, DescriptionError> {
        match node.attribute(attribute) {
            None => Ok(inherited),
            Some(name) => self.by_name.get(name).copied().ok_or_else(|| {
                tree.error(
                    node,
                    format!("{attribute}=\"{name}\": no <default> class \"{name}\""),
                )
            }),
        }
    }

    /// The value of `attribute` for a `<tag>` element of `class` that does not write it.
    pub(super) fn value(&self, class: Class, tag: &str, attribute: &str) -> Option<&'a str> {
        let mut at = Some(class);
        while let Some(c) = at {
            let own = self.classes[c]
                .elements
                .iter()
                .find(|e| e.tag_name().name() == tag)
                .and_then(|e| e.attribute(attribute));
            if own.is_some() {
                return own;
            }
            at = self.classes[c].parent;
        }
        None
    }
}
