//! TOML plumbing: parsing with spans, dotted key paths, line numbers, `--set` overrides, and
//! turning `toml`/`serde` errors into [`ScenarioError`]s that name the key.

use std::collections::HashMap;
use std::ops::Range;
use std::path::Path;

use serde::de::DeserializeOwned;
use toml::de::{DeTable, DeValue};

use super::ScenarioError;

/// One step of a key path: a table key or an array index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Seg {
    Key(String),
    Index(usize),
}

/// `a.b[1].c` spelling of a path.
pub(crate) fn fmt_path(segs: &[Seg]) -> String {
    let mut s = String::new();
    for seg in segs {
        match seg {
            Seg::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Seg::Index(i) => {
                s.push('[');
                s.push_str(&i.to_string());
                s.push(']');
            }
        }
    }
    s
}

/// The parent of a formatted path (`robots[1].face` -> `robots[1]` -> `robots`), if any.
fn parent_path(path: &str) -> Option<&str> {
    if path.is_empty() {
        return None;
    }
    let cut = path.rfind(['.', '[']).unwrap_or(0);
    Some(&path[..cut])
}

/// 1-based line and column of a byte offset.
pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let off = offset.min(text.len());
    let before = &text.as_bytes()[..off];
    let line = before.iter().filter(|b| **b == b'\n').count() + 1;
    let col = match before.iter().rposition(|b| *b == b'\n') {
        Some(p) => off - p,
        None => off + 1,
    };
    (line, col)
}

/// Line of every key (and array entry) of the original document, by formatted path.
#[derive(Debug, Default)]
pub(crate) struct LineIndex {
    lines: HashMap<String, usize>,
}

impl LineIndex {
    fn build(doc: &DeTable<'_>, text: &str) -> LineIndex {
        let mut idx = LineIndex::default();
        let mut path = Vec::new();
        idx.walk_table(doc, text, &mut path);
        idx
    }

    fn walk_table(&mut self, t: &DeTable<'_>, text: &str, path: &mut Vec<Seg>) {
        for (k, v) in t.iter() {
            path.push(Seg::Key(k.get_ref().to_string()));
            self.lines
                .insert(fmt_path(path), line_col(text, k.span().start).0);
            self.walk_value(v.get_ref(), text, path);
            path.pop();
        }
    }

    fn walk_value(&mut self, v: &DeValue<'_>, text: &str, path: &mut Vec<Seg>) {
        match v {
            DeValue::Table(t) => self.walk_table(t, text, path),
            DeValue::Array(a) => {
                for (i, e) in a.iter().enumerate() {
                    path.push(Seg::Index(i));
                    self.lines
                        .insert(fmt_path(path), line_col(text, e.span().start).0);
                    self.walk_value(e.get_ref(), text, path);
                    path.pop();
                }
            }
            _ => {}
        }
    }

    /// `line N` for a key of the file, `in `parent` at line N` for a key missing from it.
    fn describe(&self, path: &str) -> Option<String> {
        if let Some(l) = self.lines.get(path) {
            return Some(format!("line {l}"));
        }
        let mut p = parent_path(path);
        while let Some(pp) = p {
            if pp.is_empty() {
                break;
            }
            if let Some(l) = self.lines.get(pp) {
                return Some(format!("in `{pp}` at line {l}"));
            }
            p = parent_path(pp);
        }
        None
    }
}

/// A whole table-header line, `[name]` or `[[name]]` (a trailing `# comment` allowed): the
/// name, without quotes around its parts, and whether the brackets are double. `None` for any
/// other line (a nested array's continuation such as `[3.0, 1.0],`, an unclosed `[[robots]`).
fn header_line(line: &str) -> Option<(String, bool)> {
    let line = match line.find('#') {
        Some(i) => &line[..i],
        None => line,
    }
    .trim();
    let (inner, double) = if let Some(r) = line.strip_prefix("[[") {
        (r.strip_suffix("]]")?, true)
    } else {
        (line.strip_prefix('[')?.strip_suffix(']')?, false)
    };
    let name: String = inner
        .trim()
        .chars()
        .filter(|&c| c != '"' && c != '\'')
        .collect();
    let bare = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | ' ');
    // A name starts with a letter (every section here does): `[3.0]`, the last row of a
    // nested array, is not a header.
    let starts_as_name = name.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_');
    (starts_as_name && name.chars().all(bare)).then(|| (name.replace(' ', ""), double))
}

/// The name of the table header on the line holding byte `at`, when that line is one.
fn header_at(text: &str, at: usize) -> Option<String> {
    let start = text.get(..at)?.rfind('\n').map_or(0, |i| i + 1);
    let end = text.get(at..)?.find('\n').map_or(text.len(), |i| at + i);
    header_line(text.get(start..end)?).map(|(name, _)| name)
}

/// Whether `text` has both a `[name]` and a `[[name]]` header line.
fn mixes_header_forms(text: &str, name: &str) -> bool {
    let (mut single, mut double) = (false, false);
    for (n, d) in text.lines().filter_map(header_line) {
        if n == name {
            single |= !d;
            double |= d;
        }
    }
    single && double
}

/// The advice for a section written both as `[name]` and as `[[name]]`: the form its schema
/// takes (the scenario's and push file's arrays of tables, else a table).
fn header_advice(name: &str) -> String {
    if matches!(name, "robots" | "obstacles" | "pushes") {
        format!("write each entry as `[[{name}]]`")
    } else {
        format!("write it once as `[{name}]`")
    }
}

/// Best-effort key path of a bare key at `span` that the parser refused (a duplicate key, say):
/// the key text under the last table header before it.
fn key_at(text: &str, span: &Range<usize>) -> Option<String> {
    let word = text.get(span.clone())?.trim();
    if word.is_empty()
        || !word
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
    {
        return None;
    }
    let before = text.get(..span.start)?;
    let mut header: Option<String> = None;
    let mut counts: HashMap<String, usize> = HashMap::new();
    for (name, double) in before.lines().filter_map(header_line) {
        if double {
            let n = counts.entry(name.clone()).or_insert(0);
            header = Some(format!("{name}[{n}]"));
            *n += 1;
        } else {
            header = Some(name);
        }
    }
    Some(match header {
        Some(h) => format!("{h}.{word}"),
        None => word.to_string(),
    })
}

/// The innermost key or value whose span contains `span`.
fn locate(doc: &DeTable<'_>, span: &Range<usize>) -> Vec<Seg> {
    struct Best {
        len: usize,
        path: Vec<Seg>,
    }
    fn contains(outer: &Range<usize>, inner: &Range<usize>) -> bool {
        outer.start <= inner.start && inner.end <= outer.end
    }
    fn consider(best: &mut Best, s: &Range<usize>, target: &Range<usize>, path: &[Seg]) {
        if contains(s, target) && s.len() <= best.len {
            best.len = s.len();
            best.path = path.to_vec();
        }
    }
    fn table(t: &DeTable<'_>, target: &Range<usize>, path: &mut Vec<Seg>, best: &mut Best) {
        for (k, v) in t.iter() {
            path.push(Seg::Key(k.get_ref().to_string()));
            consider(best, &k.span(), target, path);
            consider(best, &v.span(), target, path);
            value(v.get_ref(), target, path, best);
            path.pop();
        }
    }
    fn value(v: &DeValue<'_>, target: &Range<usize>, path: &mut Vec<Seg>, best: &mut Best) {
        match v {
            DeValue::Table(t) => table(t, target, path, best),
            DeValue::Array(a) => {
                for (i, e) in a.iter().enumerate() {
                    path.push(Seg::Index(i));
                    consider(best, &e.span(), target, path);
                    value(e.get_ref(), target, path, best);
                    path.pop();
                }
            }
            _ => {}
        }
    }
    let mut best = Best {
        len: usize::MAX,
        path: Vec::new(),
    };
    if span.is_empty() {
        // The document itself (for example a missing top-level key).
        return best.path;
    }
    table(doc, span, &mut Vec::new(), &mut best);
    best.path
}

/// Resolves a document, every default filled in (`None` when it does not validate).
pub(crate) type Resolver<'a> = dyn Fn(&toml::Table) -> Option<toml::Table> + 'a;

/// A document ready for typed deserialisation: the text to deserialise (the file's own text, or
/// the file re-serialised after overrides), the file's line index and the overrides applied.
pub(crate) struct Prepared {
    file: std::path::PathBuf,
    work_text: String,
    lines: LineIndex,
    overridden: Vec<(String, String)>,
}

impl Prepared {
    /// Parse `text`, apply `overrides` (`dotted.key`, `toml value`).
    ///
    /// `defaults`, when given, returns the given document with every default filled in (or
    /// `None` when it does not resolve): an override that indexes an array the file leaves at
    /// its default (`planner.qf[2]`) then starts from that default, as the file with the
    /// overrides before it resolves it (`robots[0].offset_m` set first moves the default
    /// `robots[0].d_range_m`).
    pub(crate) fn new(
        text: &str,
        file: &Path,
        overrides: &[(String, String)],
        defaults: Option<&Resolver<'_>>,
    ) -> Result<Prepared, ScenarioError> {
        let err = |key: String, reason: String| ScenarioError {
            file: file.to_path_buf(),
            key,
            reason,
        };
        let doc = match DeTable::parse(text) {
            Ok(d) => d,
            Err(e) => {
                let (recovered, _) = DeTable::parse_recoverable(text);
                let mut hint = String::new();
                let (key, at) = match e.span() {
                    Some(s) => {
                        let (l, c) = line_col(text, s.start);
                        let mut key = match header_at(text, s.start) {
                            // A refused table header: name the table, and say when it is
                            // written both ways (`[robots]` and `[[robots]]`).
                            Some(name) => {
                                if mixes_header_forms(text, &name) {
                                    hint = format!(
                                        "; `{name}` is written both as a table `[{name}]` and as an array of tables `[[{name}]]`: {}",
                                        header_advice(&name)
                                    );
                                }
                                name
                            }
                            None => fmt_path(&locate(recovered.get_ref(), &s)),
                        };
                        if key.is_empty() {
                            key = key_at(text, &s).unwrap_or_default();
                        }
                        (key, format!(" (line {l}, column {c})"))
                    }
                    None => (String::new(), String::new()),
                };
                let key = if key.is_empty() {
                    "(toml syntax)".to_string()
                } else {
                    key
                };
                return Err(err(
                    key,
                    format!("invalid TOML: {}{at}{hint}", e.message().trim()),
                ));
            }
        };
        let lines = LineIndex::build(doc.get_ref(), text);
        let mut overridden = Vec::new();
        let work_text = if overrides.is_empty() {
            text.to_string()
        } else {
            let mut table: toml::Table = toml::from_str(text).map_err(|e| {
                err(
                    "(toml syntax)".into(),
                    format!("invalid TOML: {}", e.message()),
                )
            })?;
            for (k, v) in overrides {
                if let (Some(defaults), true) = (defaults, indexes_absent_array(&table, k)) {
                    // Resolved with the overrides so far (a few such keys a command line).
                    if let Some(full) = defaults(&table) {
                        copy_default_arrays(&mut table, &full, k);
                    }
                }
                let path = apply_override(&mut table, k, v)
                    .map_err(|reason| err(k.clone(), format!("override `{k}={v}`: {reason}")))?;
                overridden.push((fmt_path(&path), format!("{k}={v}")));
            }
            toml::to_string(&table).map_err(|e| {
                err(
                    "(overrides)".into(),
                    format!("cannot re-serialise the overridden document: {e}"),
                )
            })?
        };
        Ok(Prepared {
            file: file.to_path_buf(),
            work_text,
            lines,
            overridden,
        })
    }

    /// An error at `key` with `reason`, the line (or the override) appended.
    pub(crate) fn error(&self, key: &str, reason: &str) -> ScenarioError {
        // The override that made the key: the same path, or one above or below it (an
        // override `object.foo.bar` creates the unknown table `object.foo`).
        let nested = |outer: &str, inner: &str| {
            inner.starts_with(outer)
                && matches!(inner.as_bytes().get(outer.len()), Some(b'.') | Some(b'['))
        };
        let find = |hit: &dyn Fn(&str) -> bool| {
            self.overridden
                .iter()
                .rev()
                .find(|(p, _)| hit(p))
                .map(|(_, kv)| format!("set by override `{kv}`"))
        };
        // A key the file has is described by its line unless an override set it (or a
        // table above it); a key only an override made, by that override.
        let in_file = self.lines.lines.contains_key(key);
        let note = find(&|p| key == p || nested(p, key))
            .or_else(|| {
                if in_file {
                    None
                } else {
                    find(&|p| !key.is_empty() && nested(key, p))
                }
            })
            .or_else(|| self.lines.describe(key));
        let reason = match note {
            Some(n) => format!("{reason} ({n})"),
            None => reason.to_string(),
        };
        ScenarioError {
            file: self.file.clone(),
            key: if key.is_empty() {
                "(document)".to_string()
            } else {
                key.to_string()
            },
            reason,
        }
    }

    /// Checks that each of `sections` present in the document has its shape, and that no
    /// value anywhere is a date-time, so that these mistakes get their own message rather
    /// than the deserialiser's account of the type it met deeper down.
    pub(crate) fn check_shapes(&self, sections: &[(&str, Shape)]) -> Result<(), ScenarioError> {
        let table: toml::Table = toml::from_str(&self.work_text)
            .map_err(|e| self.error("", &format!("invalid TOML: {}", e.message())))?;
        for (key, shape) in sections {
            let Some(v) = table.get(*key) else { continue };
            let fits = match shape {
                Shape::Table => v.is_table(),
                Shape::ArrayOfTables => v
                    .as_array()
                    .is_some_and(|a| a.iter().all(toml::Value::is_table)),
            };
            if !fits {
                let (want, how) = match shape {
                    Shape::Table => ("a table", format!("write it as `[{key}]`")),
                    Shape::ArrayOfTables => (
                        "an array of tables",
                        format!("write each entry as `[[{key}]]`"),
                    ),
                };
                return Err(self.error(
                    key,
                    &format!("wrong type: {}, expected {want} ({how})", describe(v)),
                ));
            }
        }
        let mut path = Vec::new();
        find_in_table(&table, &mut path, &|v| v.is_datetime()).map_err(|p| {
            self.error(
                &fmt_path(&p),
                "wrong type: a date-time, expected a number, a string, a boolean or an array",
            )
        })
    }

    /// Deserialise the document into `T`, then reject any non-finite number.
    pub(crate) fn deserialize<T: DeserializeOwned>(&self) -> Result<T, ScenarioError> {
        let value: T = toml::from_str(&self.work_text).map_err(|e| self.map_de_error(&e))?;
        let table: toml::Table = toml::from_str(&self.work_text)
            .map_err(|e| self.error("", &format!("invalid TOML: {}", e.message())))?;
        let mut path = Vec::new();
        let non_finite = |v: &toml::Value| v.as_float().is_some_and(|f| !f.is_finite());
        find_in_table(&table, &mut path, &non_finite).map_err(|p| {
            self.error(
                &fmt_path(&p),
                "not a finite number (nan and inf are not allowed)",
            )
        })?;
        Ok(value)
    }

    fn map_de_error(&self, e: &toml::de::Error) -> ScenarioError {
        let msg = e.message().trim().to_string();
        let mut path = match (e.span(), DeTable::parse(&self.work_text)) {
            (Some(s), Ok(doc)) => locate(doc.get_ref(), &s),
            _ => Vec::new(),
        };
        let quoted = |m: &str| -> Option<String> {
            let a = m.find('`')?;
            let b = m[a + 1..].find('`')?;
            Some(m[a + 1..a + 1 + b].to_string())
        };
        let reason;
        if let Some(rest) = msg.strip_prefix("missing field ") {
            if let Some(f) = quoted(rest) {
                path.push(Seg::Key(f));
            }
            reason = "missing required key".to_string();
        } else if msg.starts_with("unknown field ") {
            let f = quoted(&msg).unwrap_or_default();
            if path.last() != Some(&Seg::Key(f.clone())) && !f.is_empty() {
                path.push(Seg::Key(f));
            }
            let expected = msg.split_once(", expected ").map(|x| x.1);
            reason = match expected {
                Some(x) => format!("unknown key; expected {x}"),
                None => "unknown key".to_string(),
            };
        } else if let Some(rest) = msg.strip_prefix("unexpected keys in table: ") {
            let (keys, avail) = rest.split_once(", available keys: ").unwrap_or((rest, ""));
            let first = keys.split(',').next().unwrap_or("").trim().to_string();
            if path.last() != Some(&Seg::Key(first.clone())) && !first.is_empty() {
                path.push(Seg::Key(first));
            }
            reason = if avail.is_empty() {
                "unknown key".to_string()
            } else {
                format!("unknown key; expected one of {avail}")
            };
        } else if let Some(rest) = msg.strip_prefix("invalid type: ") {
            reason = format!("wrong type: {rest}");
        } else if msg.starts_with("wanted ") {
            reason = format!("wrong type: {msg}");
        } else if let Some(rest) = msg.strip_prefix("invalid length ") {
            reason = format!("wrong number of entries: {rest}");
        } else if let Some(rest) = msg.strip_prefix("unknown variant ") {
            reason = format!("unknown value {rest}");
        } else if let Some(rest) = msg.strip_prefix("invalid value: ") {
            reason = format!("invalid value: {rest}");
        } else {
            reason = msg.clone();
        }
        self.error(&fmt_path(&path), &plain_type_names(&reason))
    }
}

/// `reason` with the deserialiser's Rust type names said in words (`expected u64` ->
/// `expected a whole number`).
fn plain_type_names(reason: &str) -> String {
    let mut out = reason.to_string();
    for (rust, words) in [
        ("expected f64", "expected a number"),
        ("expected f32", "expected a number"),
        ("expected u64", "expected a whole number (0 or more)"),
        ("expected u32", "expected a whole number (0 or more)"),
        ("expected usize", "expected a whole number (0 or more)"),
        ("expected i64", "expected a whole number"),
        ("expected a boolean", "expected true or false"),
    ] {
        // Whole words only: `expected f64` but not `expected f64x`.
        let mut from = 0;
        while let Some(at) = out[from..].find(rust).map(|i| i + from) {
            let end = at + rust.len();
            let next = out[end..].chars().next();
            if next.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                from = end;
                continue;
            }
            out.replace_range(at..end, words);
            from = at + words.len();
        }
    }
    out
}

/// The shape a top-level section must have ([`Prepared::check_shapes`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Shape {
    /// `[name]`.
    Table,
    /// `[[name]]`, any number of times.
    ArrayOfTables,
}

/// What kind of TOML value `v` is, for a message.
fn describe(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) | toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a date-time",
        toml::Value::Array(a) if a.iter().all(toml::Value::is_table) && !a.is_empty() => {
            "an array of tables"
        }
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table",
    }
}

/// The path of the first value in `t` (depth first, in the table's order) for which `bad`
/// holds.
fn find_in_table(
    t: &toml::Table,
    path: &mut Vec<Seg>,
    bad: &dyn Fn(&toml::Value) -> bool,
) -> Result<(), Vec<Seg>> {
    for (k, v) in t {
        path.push(Seg::Key(k.clone()));
        find_in_value(v, path, bad)?;
        path.pop();
    }
    Ok(())
}

fn find_in_value(
    v: &toml::Value,
    path: &mut Vec<Seg>,
    bad: &dyn Fn(&toml::Value) -> bool,
) -> Result<(), Vec<Seg>> {
    if bad(v) {
        return Err(path.clone());
    }
    match v {
        toml::Value::Table(t) => find_in_table(t, path, bad),
        toml::Value::Array(a) => {
            for (i, e) in a.iter().enumerate() {
                path.push(Seg::Index(i));
                find_in_value(e, path, bad)?;
                path.pop();
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

/// Split `robots[0].offset_m` or `robots.0.offset_m` into key names and indices. Numeric
/// names stay names here; [`apply_override`] reads them as indices where the value is an array.
fn parse_key(key: &str) -> Result<Vec<Seg>, String> {
    let key = key.trim();
    if key.is_empty() {
        return Err("empty key".into());
    }
    let mut segs = Vec::new();
    for part in key.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(p) => (&part[..p], &part[p..]),
            None => (part, ""),
        };
        if name.is_empty() {
            return Err(format!("empty key component in `{key}`"));
        }
        segs.push(Seg::Key(name.to_string()));
        while !rest.is_empty() {
            let close = rest
                .find(']')
                .ok_or_else(|| format!("unclosed `[` in `{key}`"))?;
            let idx: usize = rest[1..close]
                .trim()
                .parse()
                .map_err(|_| format!("`{}` is not an array index", &rest[1..close]))?;
            segs.push(Seg::Index(idx));
            rest = &rest[close + 1..];
            if !rest.is_empty() && !rest.starts_with('[') {
                return Err(format!("unexpected `{rest}` after `]` in `{key}`"));
            }
        }
    }
    if segs.len() > MAX_KEY_DEPTH {
        return Err(format!(
            "{} components: at most {MAX_KEY_DEPTH}",
            segs.len()
        ));
    }
    Ok(segs)
}

/// Deepest override key accepted (scenario keys are at most five deep).
const MAX_KEY_DEPTH: usize = 16;

/// A `--set` value: a TOML value (`9.5`, `"go1"`, `[1, 2]`, `{ sinusoid = { ... } }`), or, when
/// it is not valid TOML, the text as a string (so `fidelity=ideal` works unquoted).
fn parse_override_value(value: &str) -> toml::Value {
    let doc = format!("v = {value}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut t) if t.len() == 1 => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(value.into())),
        _ => toml::Value::String(value.trim().to_string()),
    }
}

/// Set `key` to `value` in `root`, creating missing intermediate tables; returns the resolved
/// path (numeric names read as indices into arrays).
/// Whether segment `seg` reads as an array index (`[2]`, or `.2` in the dotted form).
fn is_index(seg: Option<&Seg>) -> bool {
    match seg {
        Some(Seg::Index(_)) => true,
        Some(Seg::Key(k)) => k.parse::<usize>().is_ok(),
        None => false,
    }
}

/// The array index that segment `seg` names (`[2]`, or `.2` in the dotted form).
fn index_of(seg: &Seg) -> Option<usize> {
    match seg {
        Seg::Index(i) => Some(*i),
        Seg::Key(k) => k.parse().ok(),
    }
}

/// Whether `key` indexes into a key that `table` does not have (through tables and entries of
/// arrays of tables: `planner.qf[2]`, `robots[0].d_range_m[1]`).
fn indexes_absent_array(table: &toml::Table, key: &str) -> bool {
    let Ok(segs) = parse_key(key) else {
        return false;
    };
    let mut node = table;
    let mut i = 0;
    while i < segs.len() {
        let Seg::Key(k) = &segs[i] else { return false };
        match node.get(k) {
            None => return segs[i + 1..].iter().any(|s| is_index(Some(s))),
            Some(toml::Value::Table(child)) => node = child,
            Some(toml::Value::Array(entries)) => {
                // An entry of an array of tables: go on inside it.
                let entry = segs
                    .get(i + 1)
                    .and_then(index_of)
                    .and_then(|j| entries.get(j));
                match entry {
                    Some(toml::Value::Table(child)) => {
                        node = child;
                        i += 1;
                    }
                    _ => return false,
                }
            }
            Some(_) => return false,
        }
        i += 1;
    }
    false
}

/// Copies into `table`, along `key`'s path, the array that `table` lacks and `defaults` has
/// where the path indexes it (making the tables above it, as the defaults have them; entries
/// of arrays of tables are matched by index).
fn copy_default_arrays(table: &mut toml::Table, defaults: &toml::Table, key: &str) {
    let Ok(segs) = parse_key(key) else {
        return;
    };
    let (mut node, mut def) = (table, defaults);
    let mut i = 0;
    while i < segs.len() {
        let Seg::Key(k) = &segs[i] else { return };
        let indexed = is_index(segs.get(i + 1));
        if !node.contains_key(k) {
            match def.get(k) {
                Some(v @ toml::Value::Array(_)) if indexed => {
                    node.insert(k.clone(), v.clone());
                    return;
                }
                Some(toml::Value::Table(_)) if !indexed => {
                    node.insert(k.clone(), toml::Value::Table(toml::Table::new()));
                }
                _ => return,
            }
        }
        match (node.get_mut(k), def.get(k)) {
            (Some(toml::Value::Table(n)), Some(toml::Value::Table(d))) => {
                node = n;
                def = d;
            }
            (Some(toml::Value::Array(n)), Some(toml::Value::Array(d))) if indexed => {
                let Some(j) = segs.get(i + 1).and_then(index_of) else {
                    return;
                };
                match (n.get_mut(j), d.get(j)) {
                    (Some(toml::Value::Table(n)), Some(toml::Value::Table(d))) => {
                        node = n;
                        def = d;
                        i += 1;
                    }
                    _ => return,
                }
            }
            _ => return,
        }
        i += 1;
    }
}

pub(crate) fn apply_override(
    root: &mut toml::Table,
    key: &str,
    value: &str,
) -> Result<Vec<Seg>, String> {
    let raw = parse_key(key)?;
    let value = parse_override_value(value);
    let mut resolved = Vec::new();
    let mut doc = toml::Value::Table(std::mem::take(root));
    let result = set_in(&mut doc, &raw, value, &mut resolved);
    if let toml::Value::Table(t) = doc {
        *root = t;
    }
    result.map(|_| resolved)
}

fn set_in(
    node: &mut toml::Value,
    segs: &[Seg],
    value: toml::Value,
    resolved: &mut Vec<Seg>,
) -> Result<(), String> {
    let Some((seg, rest)) = segs.split_first() else {
        *node = value;
        return Ok(());
    };
    let here = if resolved.is_empty() {
        "the document".to_string()
    } else {
        format!("`{}`", fmt_path(resolved))
    };
    match node {
        toml::Value::Array(a) => {
            let i = match seg {
                Seg::Index(i) => *i,
                Seg::Key(k) => k
                    .parse()
                    .map_err(|_| format!("{here} is an array; `{k}` is not an index"))?,
            };
            let len = a.len();
            let slot = a
                .get_mut(i)
                .ok_or_else(|| format!("index {i} out of range: {here} has {len} entries"))?;
            resolved.push(Seg::Index(i));
            set_in(slot, rest, value, resolved)
        }
        toml::Value::Table(t) => {
            let Seg::Key(k) = seg else {
                return Err(format!("{here} is a table, not an array"));
            };
            resolved.push(Seg::Key(k.clone()));
            if !t.contains_key(k) {
                if rest.is_empty() {
                    t.insert(k.clone(), value);
                    return Ok(());
                }
                if matches!(rest.first(), Some(Seg::Index(_))) {
                    return Err(format!("no array `{}` to index", fmt_path(resolved)));
                }
                t.insert(k.clone(), toml::Value::Table(toml::Table::new()));
            }
            match t.get_mut(k) {
                Some(child) => set_in(child, rest, value, resolved),
                None => Err("internal: key vanished".into()),
            }
        }
        _ => Err(format!("{here} is a value, not a table or an array")),
    }
}
