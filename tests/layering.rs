//! The layering of `engine/`, checked against the room table of `docs/ARCHITECTURE.md`, which
//! this test parses, so the document and the check cannot drift apart.
//!
//! Every file of `engine/` is lexed (comments, strings and character literals dropped, so a
//! doc link or a message that names `crate::x` is no dependency). Every `use` tree, and every
//! path in code that starts with `crate::`, `super::`, `self::` or a child module the file
//! declares, is resolved from the crate root. Two rules follow:
//!
//! - **Rooms.** A file of room R may name another room T only where T is in the "may use" cell
//!   of R's row. Every top-level module of `engine/` has a row, every row has a module, and the
//!   table itself has no cycle.
//! - **No file-level import cycles** inside a room, except in `engine/gpu` (the Vulkan layer's
//!   files share one set of handles and are sealed behind `gpu/mod.rs`): the graph "file A names
//!   an item of file B" has no loop. A name reached through a module root's `pub use` (or a glob
//!   re-export of a file that defines it) counts for the file that defines it. Edges between a
//!   file and the root files of the modules around it (`mod.rs`, `lib.rs`) are left out:
//!   declaring and re-exporting its children, and holding the types they share, is what a root
//!   is for.
//!
//! The checker's lexer, resolver and table parser are tested on synthetic crates below, so a
//! broken checker cannot pass silently.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Where the table lives, relative to the repository root.
const TABLE: &str = "docs/ARCHITECTURE.md";

/// The one room whose files may import each other.
const CYCLES_ALLOWED_IN: &str = "gpu";

/// An identifier (keywords included) or a punctuation mark (`::` is one token).
#[derive(Clone, Debug)]
struct Token {
    text: String,
    line: usize,
}

fn is_identifier(text: &str) -> bool {
    let mut chars = text.chars();
    chars.next().is_some_and(|c| c == '_' || c.is_alphabetic())
        && chars.all(|c| c == '_' || c.is_alphanumeric())
}

/// Rust source → tokens, without comments, string, byte-string, raw-string and character
/// literals, and lifetimes.
fn lex(source: &str) -> Vec<Token> {
    let mut lexer = Lexer {
        chars: source.chars().collect(),
        at: 0,
        line: 1,
        tokens: Vec::new(),
    };
    while lexer.at < lexer.chars.len() {
        lexer.step();
    }
    lexer.tokens
}

struct Lexer {
    chars: Vec<char>,
    at: usize,
    line: usize,
    tokens: Vec<Token>,
}

impl Lexer {
    fn peek(&self, ahead: usize) -> Option<char> {
        self.chars.get(self.at + ahead).copied()
    }

    fn bump(&mut self) -> Option<char> {
        let c = self.peek(0)?;
        self.at += 1;
        if c == '\n' {
            self.line += 1;
        }
        Some(c)
    }

    fn push(&mut self, text: String, line: usize) {
        self.tokens.push(Token { text, line });
    }

    fn step(&mut self) {
        let line = self.line;
        match (self.peek(0).unwrap_or(' '), self.peek(1)) {
            (c, _) if c.is_whitespace() => {
                self.bump();
            }
            ('/', Some('/')) => {
                while self.peek(0).is_some_and(|c| c != '\n') {
                    self.bump();
                }
            }
            ('/', Some('*')) => self.block_comment(),
            ('"', _) => {
                self.bump();
                self.string();
            }
            ('\'', _) => self.quote(),
            (':', Some(':')) => {
                self.at += 2;
                self.push("::".into(), line);
            }
            (c, _) if c == '_' || c == '$' || c.is_alphanumeric() => self.word(),
            (c, _) => {
                self.bump();
                self.push(c.to_string(), line);
            }
        }
    }

    /// A nested `/* … */`.
    fn block_comment(&mut self) {
        let mut depth = 0;
        loop {
            match (self.peek(0), self.peek(1)) {
                (Some('/'), Some('*')) => {
                    self.at += 2;
                    depth += 1;
                }
                (Some('*'), Some('/')) => {
                    self.at += 2;
                    depth -= 1;
                    if depth == 0 {
                        return;
                    }
                }
                (Some(_), _) => {
                    self.bump();
                }
                (None, _) => return,
            }
        }
    }

    /// The rest of a string literal after its opening quote.
    fn string(&mut self) {
        while let Some(c) = self.bump() {
            match c {
                '\\' => {
                    self.bump();
                }
                '"' => return,
                _ => {}
            }
        }
    }

    /// A character literal, or a lifetime or label (dropped with its name).
    fn quote(&mut self) {
        self.bump();
        match (self.peek(0), self.peek(1)) {
            (Some('\\'), _) => {
                self.bump();
                self.bump();
                while self.bump().is_some_and(|c| c != '\'') {}
            }
            (Some(_), Some('\'')) => {
                self.bump();
                self.bump();
            }
            _ => {
                while self
                    .peek(0)
                    .is_some_and(|c| c == '_' || c.is_alphanumeric())
                {
                    self.bump();
                }
            }
        }
    }

    /// An identifier, keyword or number (`$crate` is `crate`), or the prefix of a byte, C or
    /// raw string, or a raw identifier.
    fn word(&mut self) {
        let (start, line) = (self.at, self.line);
        if self.peek(0) == Some('$') {
            self.bump();
        }
        while self
            .peek(0)
            .is_some_and(|c| c == '_' || c.is_alphanumeric())
        {
            self.bump();
        }
        let word: String = self.chars[start..self.at].iter().collect();
        match (word.as_str(), self.peek(0)) {
            ("b" | "c", Some('"')) => {
                self.bump();
                self.string();
            }
            ("b", Some('\'')) => self.quote(),
            ("r" | "br" | "cr", Some('"' | '#')) => self.raw_string_or_identifier(line),
            ("$", _) => self.push(word, line),
            _ => self.push(word.trim_start_matches('$').to_string(), line),
        }
    }

    /// After an `r`: `#…#"…"#…#` (a raw string) or `#name` (a raw identifier).
    fn raw_string_or_identifier(&mut self, line: usize) {
        let hashes = (0..).take_while(|&i| self.peek(i) == Some('#')).count();
        if self.peek(hashes) == Some('"') {
            self.at += hashes + 1;
            let closing: Vec<char> = std::iter::once('"')
                .chain(std::iter::repeat_n('#', hashes))
                .collect();
            while self.peek(0).is_some() && !self.chars[self.at..].starts_with(&closing) {
                self.bump();
            }
            self.at = (self.at + closing.len()).min(self.chars.len());
        } else {
            self.bump();
            let start = self.at;
            while self
                .peek(0)
                .is_some_and(|c| c == '_' || c.is_alphanumeric())
            {
                self.bump();
            }
            let name = self.chars[start..self.at].iter().collect();
            self.push(name, line);
        }
    }
}

/// One leaf of a `use` tree: the path as written and the name it binds (`*` for a glob).
struct UseLeaf {
    path: Vec<String>,
    bound: String,
    line: usize,
}

/// Reads the use tree at `tokens[at..]` below `prefix` into `leaves`; returns the index after.
fn use_tree(
    tokens: &[Token],
    mut at: usize,
    prefix: &[String],
    leaves: &mut Vec<UseLeaf>,
) -> usize {
    let mut path = prefix.to_vec();
    while let Some(token) = tokens.get(at) {
        match token.text.as_str() {
            "::" => at += 1,
            "{" => {
                at += 1;
                while tokens.get(at).is_some_and(|t| t.text != "}") {
                    let next = use_tree(tokens, at, &path, leaves);
                    at = if next == at { at + 1 } else { next };
                    if tokens.get(at).is_some_and(|t| t.text == ",") {
                        at += 1;
                    }
                }
                return at + 1;
            }
            "*" => {
                path.push("*".into());
                let (bound, line) = ("*".into(), token.line);
                leaves.push(UseLeaf { path, bound, line });
                return at + 1;
            }
            text if is_identifier(text) => {
                path.push(text.to_string());
                at += 1;
                if tokens.get(at).is_some_and(|t| t.text == "::") {
                    continue;
                }
                if path.last().is_some_and(|s| s == "self") {
                    path.pop();
                }
                let mut bound = path.last().cloned().unwrap_or_default();
                if tokens.get(at).is_some_and(|t| t.text == "as") {
                    bound = tokens.get(at + 1).map_or(bound, |t| t.text.clone());
                    at += 2;
                }
                leaves.push(UseLeaf {
                    path,
                    bound,
                    line: token.line,
                });
                return at;
            }
            _ => return at,
        }
    }
    at
}

/// A name one file uses: where, as written, and resolved from the crate root.
#[derive(Debug)]
struct Reference {
    line: usize,
    written: String,
    path: Vec<String>,
}

/// What the checker reads off one file.
#[derive(Default)]
struct FileFacts {
    references: Vec<Reference>,
    /// `pub use` leaves: the name bound here → the path it names.
    reexports: BTreeMap<String, Vec<String>>,
    /// `pub use …::*`: the modules whose names this file re-exports.
    globs: Vec<Vec<String>>,
    /// Items this file defines at its top level.
    items: BTreeSet<String>,
}

/// Where a token is: the file's module, the inline modules (`mod tests { … }`) around it.
struct Scope {
    module: Vec<String>,
    inline: Vec<(String, usize)>,
    depth: usize,
    children: BTreeSet<String>,
}

impl Scope {
    fn current(&self) -> Vec<String> {
        let inline = self.inline.iter().map(|(name, _)| name.clone());
        self.module.iter().cloned().chain(inline).collect()
    }

    /// `written` from the crate root, or `None` when it names another crate or a local item.
    fn resolve(&self, written: &[String]) -> Option<Vec<String>> {
        let mut base = self.current();
        let skip = match written.first()?.as_str() {
            "crate" => {
                base.clear();
                1
            }
            "self" => 1,
            "super" => {
                let supers = written.iter().take_while(|s| *s == "super").count();
                for _ in 0..supers {
                    base.pop()?;
                }
                supers
            }
            name if self.inline.is_empty() && self.children.contains(name) => 0,
            _ => return None,
        };
        base.extend(written[skip..].iter().cloned());
        Some(base)
    }
}

/// The modules a file declares as files of their own (`mod name;`).
fn declared_children(tokens: &[Token]) -> BTreeSet<String> {
    tokens
        .windows(3)
        .filter(|w| w[0].text == "mod" && is_identifier(&w[1].text) && w[2].text == ";")
        .map(|w| w[1].text.clone())
        .collect()
}

/// Whether the `use` at `tokens[at]` is public (`pub`, `pub(crate)`, `pub(in …)`).
fn is_public(tokens: &[Token], at: usize) -> bool {
    let mut before = at;
    if before > 0 && tokens[before - 1].text == ")" {
        while before > 0 && tokens[before - 1].text != "(" {
            before -= 1;
        }
        before = before.saturating_sub(1);
    }
    before > 0 && tokens[before - 1].text == "pub"
}

/// The path in code at `tokens[at..]` (segments joined by `::`) and the index after it.
fn code_path(tokens: &[Token], at: usize) -> (Vec<String>, usize) {
    let mut path = vec![tokens[at].text.clone()];
    let mut next = at + 1;
    while tokens.get(next).is_some_and(|t| t.text == "::")
        && tokens.get(next + 1).is_some_and(|t| is_identifier(&t.text))
    {
        path.push(tokens[next + 1].text.clone());
        next += 2;
    }
    (path, next)
}

fn is_path_start(tokens: &[Token], at: usize, scope: &Scope) -> bool {
    let text = tokens[at].text.as_str();
    let starts = matches!(text, "crate" | "super" | "self")
        || (scope.inline.is_empty() && scope.children.contains(text));
    let previous = at.checked_sub(1).map(|p| tokens[p].text.as_str());
    starts
        && tokens.get(at + 1).is_some_and(|t| t.text == "::")
        && !matches!(previous, Some("::" | "."))
}

const ITEM_KEYWORDS: [&str; 9] = [
    "fn", "struct", "enum", "trait", "type", "const", "static", "union", "mod",
];

/// Reads the references, re-exports and top-level items of the file of module `module`.
fn read_facts(module: &[String], tokens: &[Token]) -> FileFacts {
    let mut scope = Scope {
        module: module.to_vec(),
        inline: Vec::new(),
        depth: 0,
        children: declared_children(tokens),
    };
    let mut facts = FileFacts::default();
    let mut at = 0;
    while at < tokens.len() {
        at = read_one(tokens, at, &mut scope, &mut facts);
    }
    facts
}

/// Reads the construct at `tokens[at]` into `facts`; returns the index after it.
fn read_one(tokens: &[Token], at: usize, scope: &mut Scope, facts: &mut FileFacts) -> usize {
    let text = tokens[at].text.as_str();
    let next = tokens.get(at + 1).map(|t| t.text.as_str());
    match text {
        "use" => return read_use(tokens, at, scope, facts),
        "{" => scope.depth += 1,
        "}" => {
            if scope.inline.last().is_some_and(|&(_, d)| d == scope.depth) {
                scope.inline.pop();
            }
            scope.depth = scope.depth.saturating_sub(1);
        }
        "mod" if tokens.get(at + 2).is_some_and(|t| t.text == "{") => {
            let name = next.unwrap_or_default().to_string();
            if scope.depth == 0 && scope.inline.is_empty() {
                facts.items.insert(name.clone());
            }
            scope.depth += 1;
            scope.inline.push((name, scope.depth));
            return at + 3;
        }
        _ if is_path_start(tokens, at, scope) => {
            let (written, after) = code_path(tokens, at);
            if let Some(path) = scope.resolve(&written) {
                facts.references.push(Reference {
                    line: tokens[at].line,
                    written: written.join("::"),
                    path,
                });
            }
            return after;
        }
        _ => {}
    }
    let defines = ITEM_KEYWORDS.contains(&text) || (text == "macro_rules" && next == Some("!"));
    if defines && scope.depth == 0 && scope.inline.is_empty() {
        let name = if text == "macro_rules" { 2 } else { 1 };
        if let Some(name) = tokens.get(at + name).filter(|t| is_identifier(&t.text)) {
            facts.items.insert(name.text.clone());
        }
    }
    at + 1
}

fn read_use(tokens: &[Token], at: usize, scope: &Scope, facts: &mut FileFacts) -> usize {
    let mut leaves = Vec::new();
    let after = use_tree(tokens, at + 1, &[], &mut leaves);
    let public = is_public(tokens, at) && scope.inline.is_empty();
    for leaf in leaves {
        let Some(path) = scope.resolve(&leaf.path) else {
            continue;
        };
        if public && leaf.bound == "*" {
            facts.globs.push(path[..path.len() - 1].to_vec());
        } else if public {
            facts.reexports.insert(leaf.bound.clone(), path.clone());
        }
        facts.references.push(Reference {
            line: leaf.line,
            written: leaf.path.join("::"),
            path,
        });
    }
    after.max(at + 1)
}

/// The module of a file below `engine/`: `bake/run.rs` is `bake::run`, `bake/mod.rs` is
/// `bake`, `lib.rs` the crate root.
fn module_of(file: &str) -> Vec<String> {
    let mut segments: Vec<String> = file
        .trim_end_matches(".rs")
        .split('/')
        .map(String::from)
        .collect();
    if matches!(segments.last().map(String::as_str), Some("mod" | "lib")) {
        segments.pop();
    }
    segments
}

/// The crate as the checker sees it.
struct Crate {
    /// File paths below `engine/`, sorted.
    files: Vec<String>,
    modules: Vec<Vec<String>>,
    facts: Vec<FileFacts>,
    by_module: BTreeMap<Vec<String>, usize>,
}

impl Crate {
    /// From (path below `engine/`, source) pairs; `lib.rs` must be among them.
    fn new(sources: &[(String, String)]) -> Crate {
        let mut sources = sources.to_vec();
        sources.sort();
        let files: Vec<String> = sources.iter().map(|(file, _)| file.clone()).collect();
        let modules: Vec<Vec<String>> = files.iter().map(|f| module_of(f)).collect();
        let facts = sources
            .iter()
            .zip(&modules)
            .map(|((_, source), module)| read_facts(module, &lex(source)))
            .collect();
        let by_module = modules.iter().cloned().zip(0..).collect();
        Crate {
            files,
            modules,
            facts,
            by_module,
        }
    }

    /// The top-level modules.
    fn rooms(&self) -> BTreeSet<String> {
        self.modules
            .iter()
            .filter_map(|m| m.first().cloned())
            .collect()
    }

    /// The file that defines what `path` names: the deepest module file on the path, then
    /// through that file's re-exports (by name, then through globs of files that define the
    /// name), at most `hops` times.
    fn defining_file(&self, path: &[String], hops: usize) -> usize {
        let (file, depth) = (0..=path.len())
            .rev()
            .find_map(|n| self.by_module.get(&path[..n]).map(|&f| (f, n)))
            .expect("the crate root lib.rs");
        let Some(name) = path.get(depth).filter(|n| *n != "*" && hops > 0) else {
            return file;
        };
        let facts = &self.facts[file];
        if let Some(target) = facts.reexports.get(name) {
            let through = [target.as_slice(), &path[depth + 1..]].concat();
            return self.defining_file(&through, hops - 1);
        }
        if facts.items.contains(name) {
            return file;
        }
        for glob in &facts.globs {
            if self.facts[self.defining_file(glob, hops - 1)]
                .items
                .contains(name)
            {
                return self.defining_file(&[glob.as_slice(), &path[depth..]].concat(), hops - 1);
            }
        }
        file
    }

    fn room_of_file(&self, file: usize) -> Option<&str> {
        self.modules[file].first().map(String::as_str)
    }

    fn room_of_path<'p>(&self, path: &'p [String]) -> Option<&'p str> {
        let room = path.first()?;
        self.by_module
            .contains_key(std::slice::from_ref(room))
            .then_some(room.as_str())
    }
}

/// The rooms of the table and what each may use.
type Table = BTreeMap<String, BTreeSet<String>>;

/// The words in backticks of a table cell.
fn backticked(cell: &str) -> Vec<String> {
    cell.split('`')
        .skip(1)
        .step_by(2)
        .map(String::from)
        .collect()
}

fn cells(row: &str) -> Vec<&str> {
    let row = row.trim().trim_start_matches('|').trim_end_matches('|');
    row.split('|').map(str::trim).collect()
}

/// The first Markdown table whose header has a "may use" column: the room (in backticks) of
/// the first column, the rooms (in backticks) it may use, `—` for none.
fn parse_table(markdown: &str) -> Result<Table, String> {
    let mut lines = markdown.lines().skip_while(|line| {
        !(line.trim_start().starts_with('|') && line.to_lowercase().contains("may use"))
    });
    let header = lines
        .next()
        .ok_or_else(|| format!("no table with a \"may use\" column in {TABLE}"))?;
    let may_use = cells(header)
        .iter()
        .position(|c| c.to_lowercase() == "may use")
        .ok_or_else(|| format!("{TABLE}: the \"may use\" header is not a cell of its own"))?;
    let mut table = Table::new();
    for row in lines
        .skip(1)
        .take_while(|l| l.trim_start().starts_with('|'))
    {
        let cells = cells(row);
        let [room] = backticked(cells[0])
            .try_into()
            .map_err(|_| format!("{TABLE}: a row does not name one room in backticks: {row}"))?;
        let allowed = cells.get(may_use).map_or(Vec::new(), |c| backticked(c));
        if table.contains_key(&room) {
            return Err(format!("{TABLE}: room `{room}` has two rows"));
        }
        if allowed.contains(&room) {
            return Err(format!("{TABLE}: room `{room}` lists itself"));
        }
        table.insert(room, allowed.into_iter().collect());
    }
    for (room, allowed) in &table {
        if let Some(unknown) = allowed.iter().find(|a| !table.contains_key(*a)) {
            return Err(format!(
                "{TABLE}: `{room}` may use `{unknown}`, which has no row"
            ));
        }
    }
    Ok(table)
}

/// Rooms without a row, rows without a room, and cycles of the table.
fn table_violations(krate: &Crate, table: &Table) -> Vec<String> {
    let rooms = krate.rooms();
    let mut violations = Vec::new();
    for room in rooms.iter().filter(|r| !table.contains_key(*r)) {
        violations.push(format!(
            "engine/{room}: module `{room}` has no row in {TABLE}"
        ));
    }
    for room in table.keys().filter(|r| !rooms.contains(*r)) {
        violations.push(format!(
            "{TABLE}: room `{room}` has no module engine/{room}"
        ));
    }
    let edges: BTreeMap<&str, Vec<&str>> = table
        .iter()
        .map(|(room, allowed)| (room.as_str(), allowed.iter().map(String::as_str).collect()))
        .collect();
    for cycle in cycles(&edges) {
        violations.push(format!(
            "{TABLE}: the rooms {} use each other",
            cycle.join(", ")
        ));
    }
    violations
}

/// The strongly connected components of more than one node, each sorted, in order.
fn cycles<'n>(edges: &BTreeMap<&'n str, Vec<&'n str>>) -> Vec<Vec<&'n str>> {
    let reach = |from: &'n str| {
        let (mut seen, mut stack) = (BTreeSet::new(), vec![from]);
        while let Some(node) = stack.pop() {
            for &next in edges.get(node).into_iter().flatten() {
                if seen.insert(next) {
                    stack.push(next);
                }
            }
        }
        seen
    };
    let reached: BTreeMap<&str, BTreeSet<&str>> = edges.keys().map(|&n| (n, reach(n))).collect();
    let mut components = BTreeSet::new();
    for (&node, from_node) in &reached {
        let component: Vec<&str> = from_node
            .iter()
            .copied()
            .filter(|other| reached.get(other).is_some_and(|r| r.contains(node)))
            .collect();
        if component.len() > 1 {
            components.insert(component);
        }
    }
    components.into_iter().collect()
}

/// Every reference from one room to another that its row does not allow.
fn room_violations(krate: &Crate, table: &Table) -> Vec<String> {
    let mut violations = Vec::new();
    for (file, facts) in krate.facts.iter().enumerate() {
        let Some(room) = krate.room_of_file(file) else {
            continue;
        };
        let allowed = table.get(room);
        for reference in &facts.references {
            let Some(target) = krate.room_of_path(&reference.path) else {
                continue;
            };
            if target != room && !allowed.is_some_and(|a| a.contains(target)) {
                violations.push(format!(
                    "engine/{}:{}: `{room}` uses `{target}` ({}), which {TABLE} does not allow",
                    krate.files[file], reference.line, reference.written
                ));
            }
        }
    }
    violations.dedup();
    violations
}

/// Whether module `outer` encloses module `inner` (is a proper prefix of it).
fn encloses(outer: &[String], inner: &[String]) -> bool {
    outer.len() < inner.len() && inner.starts_with(outer)
}

/// Every loop of files that import each other inside a room (outside `gpu`), with the first
/// line of each import on it.
fn file_cycle_violations(krate: &Crate) -> Vec<String> {
    let mut first_use: BTreeMap<(&str, &str), (usize, &str)> = BTreeMap::new();
    for (file, facts) in krate.facts.iter().enumerate() {
        let room = krate.room_of_file(file);
        if room.is_none() || room == Some(CYCLES_ALLOWED_IN) {
            continue;
        }
        for reference in &facts.references {
            let target = krate.defining_file(&reference.path, 8);
            let (from, to) = (&krate.modules[file], &krate.modules[target]);
            if target != file
                && krate.room_of_file(target) == room
                && !encloses(from, to)
                && !encloses(to, from)
            {
                let key = (krate.files[file].as_str(), krate.files[target].as_str());
                first_use
                    .entry(key)
                    .or_insert((reference.line, &reference.written));
            }
        }
    }
    let mut edges: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for &(from, to) in first_use.keys() {
        edges.entry(from).or_default().push(to);
    }
    cycles(&edges)
        .into_iter()
        .map(|cycle| {
            let mut message = format!("file-level import cycle: {}", cycle.join(" ⇄ "));
            for (&(from, to), &(line, written)) in &first_use {
                if cycle.contains(&from) && cycle.contains(&to) {
                    message += &format!("\n    engine/{from}:{line} uses {to} ({written})");
                }
            }
            message
        })
        .collect()
}

/// Every violation of the table and of the no-cycle rule.
fn check(krate: &Crate, table: &Table) -> Vec<String> {
    let mut violations = table_violations(krate, table);
    violations.extend(room_violations(krate, table));
    violations.extend(file_cycle_violations(krate));
    violations
}

/// Every `.rs` file below `dir`, as (path relative to `root`, source).
fn read_sources(root: &Path, dir: &Path, out: &mut Vec<(String, String)>) {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    for entry in entries {
        let path = entry.expect("a directory entry").path();
        if path.is_dir() {
            read_sources(root, &path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            let source = std::fs::read_to_string(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let relative = path.strip_prefix(root).expect("below engine/");
            out.push((relative.to_string_lossy().replace('\\', "/"), source));
        }
    }
}

#[test]
fn engine_follows_the_architecture_table() {
    let repository = Path::new(env!("CARGO_MANIFEST_DIR"));
    let markdown =
        std::fs::read_to_string(repository.join(TABLE)).unwrap_or_else(|e| panic!("{TABLE}: {e}"));
    let table = parse_table(&markdown).unwrap_or_else(|e| panic!("{e}"));
    let engine = repository.join("engine");
    let mut sources = Vec::new();
    read_sources(&engine, &engine, &mut sources);
    let krate = Crate::new(&sources);
    let references: usize = krate.facts.iter().map(|f| f.references.len()).sum();
    // A lexer or resolver that found nothing would pass every rule.
    assert!(
        krate.files.len() > 50 && references > 300,
        "read only {} files and {references} references",
        krate.files.len()
    );
    let violations = check(&krate, &table);
    assert!(
        violations.is_empty(),
        "{} violation(s) of the layering in {TABLE}:\n{}",
        violations.len(),
        violations.join("\n")
    );
}

// ---------------------------------------------------------------------------------------
// The checker on synthetic input.

fn synthetic(files: &[(&str, &str)]) -> Crate {
    let sources: Vec<(String, String)> = files
        .iter()
        .map(|&(file, source)| (file.to_string(), source.to_string()))
        .collect();
    Crate::new(&sources)
}

fn paths(facts: &FileFacts) -> Vec<String> {
    facts.references.iter().map(|r| r.path.join("::")).collect()
}

#[test]
fn comments_strings_characters_and_lifetimes_are_no_dependency() {
    let source = r####"
        //! [`crate::a`] in a doc comment
        /* crate::b /* nested crate::c */ crate::d */
        fn f<'crate_like>(x: &'crate_like str) -> char {
            let _ = "crate::e \" crate::f";
            let _ = r#"crate::g " crate::h"#;
            let _ = b"crate::i";
            let _ = ('"', '\'', b'"', '\u{22}');
            crate::scene::load(x)
        }
    "####;
    let facts = read_facts(&["bake".into()], &lex(source));
    assert_eq!(paths(&facts), ["scene::load"]);
    assert_eq!(facts.references[0].line, 9);
}

#[test]
fn use_trees_and_code_paths_resolve_from_the_crate_root() {
    let source = "
        use crate::{scene::{self, Scene}, slf::raw as r};
        use super::shard::*;
        pub(crate) use self::inner::Thing;
        use glam::Vec3;
        mod inner;
        fn f() { crate::math::hash(1); super::super::trace::go(); inner::g(); }
        mod tests { use super::*; fn g() { super::helper(); } }
    ";
    let facts = read_facts(&["bake".into(), "run".into()], &lex(source));
    let expected = [
        "scene",
        "scene::Scene",
        "slf::raw",
        "bake::shard::*",
        "bake::run::inner::Thing",
        "math::hash",
        "trace::go",
        "bake::run::inner::g",
        "bake::run::*",
        "bake::run::helper",
    ];
    assert_eq!(paths(&facts), expected);
    assert_eq!(
        facts.reexports["Thing"].join("::"),
        "bake::run::inner::Thing"
    );
    assert!(facts.items.contains("f") && facts.items.contains("tests"));
    assert!(!facts.items.contains("g"), "an item of an inline module");
}

const TABLE_MD: &str = "
Some prose with a | pipe.

| room | owns | may use |
|---|---|---|
| `low` | the bottom, `not a room` in owns | — |
| `high` | the top | `low` |

| other | table |
|---|---|
";

#[test]
fn the_table_parser_reads_rooms_and_refuses_what_it_cannot_check() {
    let table = parse_table(TABLE_MD).unwrap();
    assert_eq!(table.len(), 2);
    assert!(table["low"].is_empty());
    assert_eq!(table["high"].iter().collect::<Vec<_>>(), ["low"]);
    let unknown = TABLE_MD.replace("| `low` |\n", "| `low`, `mid` |\n");
    assert!(parse_table(&unknown).unwrap_err().contains("`mid`"));
    let twice = TABLE_MD.replace("| `high` | the top", "| `low` | the top");
    assert!(parse_table(&twice).unwrap_err().contains("two rows"));
    assert!(parse_table("no table here").is_err());
}

#[test]
fn a_room_naming_one_its_row_does_not_allow_is_reported_with_file_and_line() {
    let krate = synthetic(&[
        ("lib.rs", "pub mod high;\npub mod low;\npub mod extra;\n"),
        (
            "low/mod.rs",
            "/// [`crate::high`]\nfn f() {\n    crate::high::go();\n}\n",
        ),
        ("high/mod.rs", "use crate::low::f;\n"),
        ("extra.rs", ""),
    ]);
    let table = parse_table(TABLE_MD).unwrap();
    assert_eq!(
        check(&krate, &table),
        [
            "engine/extra: module `extra` has no row in docs/ARCHITECTURE.md",
            "engine/low/mod.rs:3: `low` uses `high` (crate::high::go), which \
             docs/ARCHITECTURE.md does not allow",
        ]
    );
    let cyclic = TABLE_MD.replace("| the bottom, `not a room` in owns | — |", "| | `high` |");
    let violations = table_violations(&krate, &parse_table(&cyclic).unwrap());
    assert!(violations
        .iter()
        .any(|v| v.contains("high, low use each other")));
}

#[test]
fn file_cycles_are_found_through_reexports_but_not_in_gpu_nor_with_a_root() {
    let krate = synthetic(&[
        ("lib.rs", "pub mod m;\npub mod gpu;\n"),
        (
            "m/mod.rs",
            "mod a;\nmod b;\nmod c;\npub use b::Mode;\npub use c::*;\npub struct Shared;\n",
        ),
        (
            "m/a.rs",
            "use super::Shared;\nuse super::Mode;\npub fn helper() {}\n",
        ),
        (
            "m/b.rs",
            "use super::{Shared, a::helper};\npub enum Mode {}\n",
        ),
        (
            "m/c.rs",
            "pub struct Globbed;\nfn f() { super::a::helper(); }\n",
        ),
        ("m/d.rs", "use super::Globbed;\n"),
        ("gpu/mod.rs", "mod x;\nmod y;\n"),
        ("gpu/x.rs", "use super::y::Y;\npub struct X;\n"),
        ("gpu/y.rs", "use super::x::X;\npub struct Y;\n"),
    ]);
    let d = krate.by_module[&["m".to_string(), "d".to_string()][..]];
    let globbed = &krate.facts[d].references[0].path;
    assert_eq!(krate.files[krate.defining_file(globbed, 8)], "m/c.rs");
    assert_eq!(
        file_cycle_violations(&krate),
        ["file-level import cycle: m/a.rs ⇄ m/b.rs\n    \
          engine/m/a.rs:2 uses m/b.rs (super::Mode)\n    \
          engine/m/b.rs:1 uses m/a.rs (super::a::helper)"]
    );
}
