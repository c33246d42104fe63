//! Span lookup: where a key is in the file (its line), whether the file sets it, what it says.
//! Errors of the parser come with a byte span ([`key_at`] names the key there); errors of the
//! validation come with a key ([`Ctx::line_of`] finds its line).

use super::ConfigError;
use std::fmt;
use toml::Spanned;
use toml::de::{DeTable, DeValue};

/// 1-based line and column of a byte offset.
pub(super) fn line_col(text: &str, pos: usize) -> (usize, usize) {
    let pos = pos.min(text.len());
    let before = text.get(..pos).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before.get(start..).map_or(0, |s| s.chars().count()) + 1;
    (line, column)
}

fn overlaps(span: &std::ops::Range<usize>, target: &std::ops::Range<usize>) -> bool {
    span.start <= target.start && target.start < span.end.max(span.start + 1)
}

/// The dotted path of the deepest key whose key or value span holds the start of `target`.
pub(super) fn key_at(doc: &DeTable<'_>, target: &std::ops::Range<usize>) -> Option<String> {
    fn walk(
        table: &DeTable<'_>,
        target: &std::ops::Range<usize>,
        path: &mut Vec<String>,
        best: &mut Option<Vec<String>>,
    ) {
        for (k, v) in table.iter() {
            path.push(k.get_ref().to_string());
            visit(v, target, path, best, overlaps(&k.span(), target));
            path.pop();
        }
    }
    fn visit(
        v: &Spanned<DeValue<'_>>,
        target: &std::ops::Range<usize>,
        path: &mut Vec<String>,
        best: &mut Option<Vec<String>>,
        on_key: bool,
    ) {
        if (on_key || overlaps(&v.span(), target))
            && best.as_ref().is_none_or(|b| b.len() <= path.len())
        {
            *best = Some(path.clone());
        }
        match v.get_ref() {
            DeValue::Table(t) => walk(t, target, path, best),
            DeValue::Array(a) => {
                for (i, item) in a.iter().enumerate() {
                    if let Some(last) = path.last_mut() {
                        let base = last.clone();
                        *last = format!("{base}[{i}]");
                        visit(item, target, path, best, false);
                        if let Some(last) = path.last_mut() {
                            *last = base;
                        }
                    }
                }
            }
            _ => {}
        }
    }
    let mut best = None;
    walk(doc, target, &mut Vec::new(), &mut best);
    best.map(|p| p.join("."))
}

/// The span of a dotted key (array indices ignored), or of its deepest ancestor in the file.
fn key_span(doc: &DeTable<'_>, key: &str) -> Option<std::ops::Range<usize>> {
    let mut table = doc;
    let mut found = None;
    for part in key.split('.') {
        let name = part.split('[').next().unwrap_or(part);
        let (k, v) = table.iter().find(|(k, _)| k.get_ref().as_ref() == name)?;
        found = Some(k.span());
        match v.get_ref() {
            DeValue::Table(t) => table = t,
            _ => break,
        }
    }
    found
}

/// The validation context: the origin and, for text, the parsed document (for lines).
pub(super) struct Ctx<'a> {
    pub(super) origin: &'a str,
    pub(super) text: &'a str,
    pub(super) doc: Option<&'a DeTable<'a>>,
}

impl Ctx<'_> {
    /// The value of a key as written in the file, else a placeholder.
    pub(super) fn value_text(&self, key: &str) -> String {
        let found = self.doc.and_then(|doc| {
            let mut table = doc;
            let mut value = None;
            for part in key.split('.') {
                let (_, v) = table.iter().find(|(k, _)| k.get_ref().as_ref() == part)?;
                value = Some(v);
                if let DeValue::Table(t) = v.get_ref() {
                    table = t;
                }
            }
            value.and_then(|v| match v.get_ref() {
                DeValue::Table(_) => None,
                _ => self.text.get(v.span()).map(str::to_owned),
            })
        });
        found.unwrap_or_else(|| "(default)".to_owned())
    }

    /// The 1-based line of a key, else of its deepest ancestor in the file.
    pub(super) fn line_of(&self, key: &str) -> Option<usize> {
        let doc = self.doc?;
        // The key itself, else its deepest ancestor present in the file.
        let mut k = key;
        loop {
            if let Some(span) = key_span(doc, k) {
                return Some(line_col(self.text, span.start).0);
            }
            k = &k[..k.rfind('.')?];
        }
    }

    /// The error for a value out of range.
    pub(super) fn invalid(
        &self,
        key: &str,
        value: impl fmt::Display,
        expected: impl Into<String>,
    ) -> ConfigError {
        ConfigError::Invalid {
            file: self.origin.to_owned(),
            key: key.to_owned(),
            line: self.line_of(key),
            value: value.to_string(),
            expected: expected.into(),
        }
    }

    /// Whether the exact key is written in the file.
    pub(super) fn present(&self, key: &str) -> bool {
        self.doc.is_some_and(|doc| {
            key_span(doc, key).is_some_and(|span| {
                // `key_span` falls back to an ancestor; compare the key text itself.
                let last = key.rsplit('.').next().unwrap_or(key);
                self.text
                    .get(span)
                    .is_some_and(|t| t.trim_matches('"') == last)
            })
        })
    }
}
