//! The pest parser and the lowering of its parse tree into [`ast`](super::ast).
//!
//! pest [`Pair`]s never leave this module. Parsing never fails: problems become diagnostics, and
//! the parser goes on with the next item after a syntax error.

use super::ast::*;
use crate::diag::{Code, Diagnostic};
use crate::span::Span;
use pest::Parser;
use pest::iterators::Pair;

#[derive(pest_derive::Parser)]
#[grammar = "../grammar/stl.pest"]
struct StlParser;

/// How deep `(`, `[` and `{` may nest before the front end refuses the file.
pub const MAX_NESTING: usize = 256;

/// How deep operators may nest in a formula or term, counting every operator applied: each
/// `!`, unary `-` and temporal operator, each operator of a chain of binary operators (a sum
/// of three terms nests 2 deep; `->` chains likewise), one per quantifier, predicate, call and
/// `&&` or `||` chain (those are n-ary). The parser counts chains generously (every operand
/// of a chain as deep as its deepest), and the checker counts again after macro expansion.
/// No later phase recurses deeper than this, so none can run out of stack.
pub const MAX_DEPTH: usize = 1000;

/// The reserved words (docs/language.md): not names.
pub const RESERVED: &[&str] = &[
    "param",
    "region",
    "agent",
    "fleet",
    "planner",
    "let",
    "mission",
    "box",
    "ball",
    "forall",
    "exists",
    "pair",
    "in",
    "agents",
    "always",
    "eventually",
    "until",
    "not",
    "and",
    "or",
    "implies",
    "iff",
    "true",
    "false",
];

/// The words that start an item; the parser resumes at one of them after a syntax error.
const ITEM_KEYWORDS: &[&str] = &[
    "param", "region", "agent", "fleet", "planner", "let", "mission",
];

/// The result of parsing: the items that parsed, the names of those that did not, and what was
/// wrong.
#[derive(Debug, Default)]
pub struct Parsed {
    /// The items that parsed.
    pub file: File,
    /// Items that failed to parse, as `(keyword, name)` when a name could be read. The checker
    /// does not report uses of these names as unknown, since they were defined, only badly.
    pub broken: Vec<(String, Option<String>)>,
    /// Syntax diagnostics.
    pub diagnostics: Vec<Diagnostic>,
}

/// Parses a whole mission file.
pub fn parse(src: &str) -> Parsed {
    parse_with(src, true)
}

/// [`parse`], with the conjunct-at-a-time reading of missions on or off (the tests compare).
fn parse_with(src: &str, by_conjuncts: bool) -> Parsed {
    let mut out = Parsed::default();
    let limit = match prescan(src) {
        Ok(limit) => limit,
        Err(d) => {
            // Nothing was parsed: later phases must not report what is "missing".
            out.diagnostics.push(*d);
            out.broken.push(("mission".to_string(), None));
            return out;
        }
    };
    let (src_full, src) = (src, &src[..limit.end]);
    if let Some(d) = limit.diag {
        out.diagnostics.push(d);
    }
    // pest's error detail is a process-wide switch; parses take turns so that flipping it
    // (fast parse without it, detailed parse of a failing item) is never seen by another.
    let _turn = PARSE_TURN.lock().unwrap_or_else(|e| e.into_inner());
    let mut pos = 0;
    while pos <= src.len() {
        let rest = &src[pos..];
        if let Some((item, end)) = by_conjuncts
            .then(|| mission_by_conjuncts(rest, pos, &mut out.diagnostics))
            .flatten()
        {
            out.file.items.push(item);
            pos += end;
            continue;
        }
        match parse_rule(Rule::next_item, rest) {
            Ok(mut pairs) => {
                let top = pairs.next().expect("next_item always yields its pair");
                let Some(inner) = top.into_inner().next() else {
                    break;
                };
                if inner.as_rule() == Rule::end_of_input {
                    break;
                }
                let end = inner.as_span().end();
                let mut lower = Lower {
                    base: pos,
                    diags: &mut out.diagnostics,
                    depth: 0,
                    too_deep: false,
                };
                out.file.items.push(lower.item(inner));
                pos += end;
            }
            Err(e) => {
                let (at, punct) = match furthest_punctuation(rest, &e) {
                    Some((at, tokens)) => (pos + at, Some(tokens)),
                    None => (pos + error_pos(&e), None),
                };
                out.diagnostics
                    .push(syntax_error(src_full, pos, at, &e, punct));
                out.broken.push(item_head(rest));
                match resync(src, pos, at) {
                    Some(next) => pos = next,
                    None => break,
                }
            }
        }
    }
    out
}

/// Held for the whole of [`parse_with`] (see there).
static PARSE_TURN: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// `rule` at the start of `text`, without pest's error detail (which allocates for every
/// token tried and makes a successful parse about 3 times slower). Only under [`PARSE_TURN`].
fn fast_parse(
    rule: Rule,
    text: &str,
) -> Result<pest::iterators::Pairs<'_, Rule>, Box<pest::error::Error<Rule>>> {
    pest::set_error_detail(false);
    StlParser::parse(rule, text).map_err(Box::new)
}

/// `rule` at the start of `text`: fast, and when that fails once more with pest's error
/// detail, whose expected tokens the diagnostic names. Only under [`PARSE_TURN`].
fn parse_rule(
    rule: Rule,
    text: &str,
) -> Result<pest::iterators::Pairs<'_, Rule>, pest::error::Error<Rule>> {
    if let Ok(pairs) = fast_parse(rule, text) {
        return Ok(pairs);
    }
    pest::set_error_detail(true);
    StlParser::parse(rule, text)
}

/// Reads a `mission` item whose formula is a conjunction of two or more parts 65 conjuncts at
/// a time (see `mission_open` in the grammar), so that pest's token queue holds those, not the
/// file. Returns the item and its end in `rest`, or `None` (nothing consumed, nothing
/// reported) when `rest` does not start with such an item: then the whole-item parse reads
/// it, and reports its errors. Both ways build the same tree (tested).
fn mission_by_conjuncts(
    rest: &str,
    base: usize,
    diags: &mut Vec<Diagnostic>,
) -> Option<(Item, usize)> {
    let open = fast_parse(Rule::mission_open, rest).ok()?.next()?;
    let kw = open.into_inner().next()?;
    let (kw_start, mut off) = (kw.as_span().start(), kw.as_span().end());
    let mut local = Vec::new();
    let mut lower = Lower {
        base,
        diags: &mut local,
        // The operands of an n-ary `&&` (`Lower::nary`).
        depth: 1,
        too_deep: false,
    };
    let mut parts = Vec::new();
    let end = 'read: loop {
        let batch = fast_parse(Rule::conjuncts, &rest[off..]).ok()?.next()?;
        lower.base = base + off;
        let mut end = off;
        for p in batch.into_inner() {
            match p.as_rule() {
                Rule::until_chain => {
                    lower.depth = 1;
                    parts.push(lower.until_chain(p));
                }
                Rule::and_op => end = off + p.as_span().end(),
                _ if parts.len() == 1 => return None, // one conjunct: nothing to gain
                _ => break 'read off + p.as_span().end(),
            }
        }
        off = end;
    };
    let first = parts.first()?.span;
    let formula_span = first.to(parts.last()?.span);
    diags.append(&mut local);
    let item = Item {
        kind: ItemKind::Mission {
            keyword: Span::new(base + kw_start, base + kw.as_span().end()),
            body: Formula {
                kind: FormulaKind::And(parts),
                span: formula_span,
            },
        },
        span: Span::new(base + kw_start, base + end),
    };
    Some((item, end))
}

struct Limit {
    end: usize,
    diag: Option<Diagnostic>,
}

/// Finds unterminated block comments (parsing stops there) and refuses nesting deeper than
/// [`MAX_NESTING`] (so that no later recursive pass can run out of stack).
fn prescan(src: &str) -> Result<Limit, Box<Diagnostic>> {
    let b = src.as_bytes();
    let (mut i, mut depth) = (0, 0usize);
    while i < b.len() {
        match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
            }
            b'/' if b.get(i + 1) == Some(&b'*') => match src[i + 2..].find("*/") {
                Some(off) => i += 2 + off + 1,
                None => {
                    let d = Diagnostic::new(
                        Code::UnterminatedComment,
                        Span::new(i, i + 2),
                        "block comment is never closed",
                    )
                    .label("this `/*` has no matching `*/`")
                    .help("close the comment with `*/` (block comments do not nest)");
                    return Ok(Limit {
                        end: i,
                        diag: Some(d),
                    });
                }
            },
            b'(' | b'[' | b'{' => {
                depth += 1;
                if depth > MAX_NESTING {
                    return Err(Box::new(
                        Diagnostic::new(
                            Code::NestingTooDeep,
                            Span::new(i, i + 1),
                            format!("brackets nested more than {MAX_NESTING} deep"),
                        )
                        .label("too deep")
                        .help("split the formula with `let` definitions"),
                    ));
                }
            }
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
        i += 1;
    }
    Ok(Limit {
        end: src.len(),
        diag: None,
    })
}

fn error_pos(e: &pest::error::Error<Rule>) -> usize {
    match e.location {
        pest::error::InputLocation::Pos(p) => p,
        pest::error::InputLocation::Span((p, _)) => p,
    }
}

/// The next place after a syntax error at `at` where an item keyword starts a line.
fn resync(src: &str, item_start: usize, at: usize) -> Option<usize> {
    let mut line_start = src[..at].rfind('\n').map_or(0, |i| i + 1);
    loop {
        let line_end = src[line_start..]
            .find('\n')
            .map_or(src.len(), |i| line_start + i);
        let line = &src[line_start..line_end];
        let indent = line.len() - line.trim_start().len();
        let q = line_start + indent;
        if q >= at && q > item_start && starts_item(&src[q..]) {
            return Some(q);
        }
        if line_end >= src.len() {
            return None;
        }
        line_start = line_end + 1;
    }
}

fn starts_item(text: &str) -> bool {
    ITEM_KEYWORDS.iter().any(|k| {
        text.starts_with(k)
            && !text[k.len()..].starts_with(|c: char| c.is_ascii_alphanumeric() || c == '_')
    })
}

/// The keyword and name of an item that failed to parse, when they can be read.
/// `text` after leading white space and comments (`// ...` lines, `/* ... */` blocks).
fn skip_trivia(mut text: &str) -> &str {
    loop {
        let t = text.trim_start();
        if let Some(rest) = t.strip_prefix("//") {
            text = rest.find('\n').map_or("", |i| &rest[i..]);
        } else if let Some(rest) = t.strip_prefix("/*") {
            text = rest.find("*/").map_or("", |i| &rest[i + 2..]);
        } else {
            return t;
        }
    }
}

/// The keyword and name of the item at the start of `text` (after comments).
fn item_head(text: &str) -> (String, Option<String>) {
    let mut words = skip_trivia(text)
        .split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .filter(|w| !w.is_empty());
    let kw = words.next().unwrap_or("").to_string();
    let name = if kw == "planner" || kw == "mission" {
        None
    } else {
        words.next().map(String::from)
    };
    (kw, name)
}

/// What a rule is called in an "expected ..." list, or `None` to leave it out.
fn describe(rule: Rule) -> Option<&'static str> {
    use Rule::*;
    Some(match rule {
        ident => "a name",
        number | quantity => "a number",
        unit => "a time unit",
        kw_param => "`param`",
        kw_region => "`region`",
        kw_agent => "`agent`",
        kw_agents => "`agents`",
        kw_fleet => "`fleet`",
        kw_planner => "`planner`",
        kw_let => "`let`",
        kw_mission => "`mission`",
        kw_box => "`box`",
        kw_ball => "`ball`",
        kw_forall => "`forall`",
        kw_exists => "`exists`",
        kw_pair => "`pair`",
        kw_in => "`in`",
        kw_always => "`always`",
        kw_eventually => "`eventually`",
        kw_until => "`until`",
        kw_not => "`not`",
        kw_and | and_op => "`&&`",
        kw_or | or_op => "`||`",
        kw_implies | implies_op => "`->`",
        kw_iff | iff_op => "`<->`",
        kw_true => "`true`",
        kw_false => "`false`",
        kw_except => "`except`",
        letter_u => "`U[a, b]`",
        until_op => "`until[a, b]`",
        cmp_op => "a comparison (`<=`, `>=`, `<`, `>`)",
        add_op | mul_op => "an arithmetic operator",
        interval => "an interval `[a, b]`",
        formula | imp_chain | or_chain | and_chain | until_chain | unary | atom | term_atom => {
            "a formula"
        }
        expr | sum | product | neg_term | postfix | primary => "a term",
        region_expr | box_expr | ball_expr | region_ref => "a region",
        field | assign_field | in_field => "a field",
        set_expr | set_literal => "a set (a fleet, `agents` or `{a, b}`)",
        end_of_input | EOI => "end of input",
        param_item | region_item | agent_item | fleet_item | planner_item | let_item
        | mission_item => {
            "an item (`param`, `region`, `agent`, `fleet`, `planner`, `let`, `mission`)"
        }
        _ => return None,
    })
}

/// Whether `token` is punctuation (keywords and operators are described by their rules).
fn is_punctuation(token: &str) -> bool {
    !token.is_empty() && token.chars().all(|c| "(){}[];:,=".contains(c))
}

/// Where pest got furthest when that was a punctuation mark, such as the `;` after a complete
/// `box(...)`: pest's error position counts only rules, so it would point back inside the box.
/// Returns the place after the trivia there, in `rest`, and the marks expected.
fn furthest_punctuation(rest: &str, e: &pest::error::Error<Rule>) -> Option<(usize, Vec<String>)> {
    let attempts = e.parse_attempts()?;
    let at = attempts.max_position;
    if at <= error_pos(e) || at > rest.len() || !rest.is_char_boundary(at) {
        return None;
    }
    let mut tokens: Vec<String> = Vec::new();
    for t in attempts.expected_tokens() {
        let t = format!("`{t}`");
        if is_punctuation(&t[1..t.len() - 1]) && !tokens.contains(&t) {
            tokens.push(t);
        }
    }
    if tokens.is_empty() {
        return None;
    }
    Some((rest.len() - skip_trivia(&rest[at..]).len(), tokens))
}

/// The word (letters, digits, `_`) at the end of `text`, maybe empty.
fn trailing_word(text: &str) -> &str {
    &text[text
        .trim_end_matches(|c: char| c.is_ascii_alphanumeric() || c == '_')
        .len()..]
}

/// What may follow the term that `before` ends with (see [`what_follows`]).
#[derive(Debug, PartialEq)]
enum Follows {
    /// Only what continues a term: a number, a field, a sum, a bracketed term inside a term.
    Term,
    /// Only what continues a formula: a bracketed formula.
    Formula,
    /// Both: a name or a call (a `let` or an agent, a macro or a function), a bracketed term.
    Either,
}

/// What may follow the term at the end of `before` (an item's text up to a syntax error), read
/// from the text: the grammar reads every atom as a term, maybe compared (`term_atom`), so at
/// the end of one pest expects both what continues a term and what continues a formula.
fn what_follows(before: &str) -> Follows {
    // The text without the comments and spaces at its end.
    let mut text = before.trim_end();
    loop {
        let last_line = &text[text.rfind('\n').map_or(0, |i| i + 1)..];
        if let Some(c) = last_line.find("//") {
            text = text[..text.len() - last_line.len() + c].trim_end();
        } else if text.ends_with("*/") {
            match text[..text.len() - 2].rfind("/*") {
                Some(c) => text = text[..c].trim_end(),
                None => return Follows::Either,
            }
        } else {
            break;
        }
    }
    let start = match text.chars().last() {
        Some(')') => {
            let mut depth = 0usize;
            let matching = text.char_indices().rev().find(|&(_, c)| {
                match c {
                    ')' => depth += 1,
                    '(' => depth = depth.saturating_sub(1),
                    _ => return false,
                }
                depth == 0
            });
            let Some((open, _)) = matching else {
                return Follows::Either;
            };
            let head = text[..open].trim_end();
            let word = trailing_word(head);
            if !word.is_empty() && !RESERVED.contains(&word) {
                head.len() - word.len() // a call
            } else if fast_parse(Rule::whole_term, &text[open + 1..text.len() - 1]).is_ok() {
                open
            } else {
                return Follows::Formula;
            }
        }
        Some(_) if !trailing_word(text).is_empty() => {
            let word = trailing_word(text);
            let rest = &text[..text.len() - word.len()];
            if word.starts_with(|c: char| c.is_ascii_digit()) || rest.ends_with('.') {
                return Follows::Term; // a number, maybe with its unit, or a field
            }
            rest.len()
        }
        _ => return Follows::Term, // `]`: an index or a vector
    };
    let prev = text[..start].trim_end();
    if !prev.ends_with("->") && prev.ends_with(['+', '-', '*', '/', '.']) {
        Follows::Term // an operand of a sum or a product
    } else {
        Follows::Either
    }
}

/// Whether the innermost bracket open at the end of `before` (an item's text up to a syntax
/// error) holds a term, not a formula: it follows an arithmetic operator, a comparison, `,`,
/// `[`, a function's name or `box`/`ball`, or the `=` of an item other than `let`.
fn in_term_bracket(before: &str) -> bool {
    let mut depth = 0usize;
    let open = before.char_indices().rev().find(|&(_, c)| {
        match c {
            ')' => depth += 1,
            '(' if depth == 0 => return true,
            '(' => depth -= 1,
            _ => {}
        }
        false
    });
    let Some((open, _)) = open else {
        return false;
    };
    let head = before[..open].trim_end_matches(|c: char| c == '(' || c.is_whitespace());
    let word = trailing_word(head);
    if !word.is_empty() {
        return word == "box" || word == "ball" || !RESERVED.contains(&word);
    }
    if head.ends_with("->") || head.ends_with("&&") || head.ends_with("||") || head.ends_with('!') {
        return false;
    }
    if head.ends_with(['<', '>', '+', '-', '*', '/', ',', '[']) {
        return true;
    }
    if head.ends_with('=') {
        let cmp = head.ends_with("==")
            || head.ends_with("<=")
            || head.ends_with(">=")
            || head.ends_with("!=");
        return cmp || !before.trim_start().starts_with("let");
    }
    false
}

/// The diagnostic for a syntax error at `at`. `punct`: the marks expected there when pest got
/// furthest with one (see [`furthest_punctuation`]); else the rules and marks pest reports.
fn syntax_error(
    src: &str,
    item_start: usize,
    at: usize,
    e: &pest::error::Error<Rule>,
    punct: Option<Vec<String>>,
) -> Diagnostic {
    let mut expected: Vec<String> = Vec::new();
    let mut push = |s: String| {
        if !expected.contains(&s) {
            expected.push(s);
        }
    };
    if let Some(marks) = punct {
        marks.into_iter().for_each(&mut push);
    } else {
        if let pest::error::ErrorVariant::ParsingError { positives, .. } = &e.variant {
            for r in positives {
                if let Some(d) = describe(*r) {
                    push(d.to_string());
                }
            }
        }
        if let Some(attempts) = e.parse_attempts() {
            for t in attempts.expected_tokens() {
                let token = t.to_string();
                if is_punctuation(&token) {
                    push(format!("`{token}`"));
                }
            }
        }
    }
    if expected.iter().any(|x| x == "a formula" || x == "a term") {
        expected.retain(|x| x != "`(`" && x != "`[`");
    }
    // Right after a term that stands alone where a formula may stand, pest expects what goes on
    // with a term and what goes on with a formula: only one of them can follow most terms.
    let term_goes_on = |x: &String| {
        x == "`in`" || x.starts_with("a comparison") || x == "an arithmetic operator" || x == "`==`"
    };
    let formula_goes_on = |x: &String| {
        matches!(
            x.as_str(),
            "`&&`" | "`||`" | "`until[a, b]`" | "`U[a, b]`" | "`->`" | "`<->`" | "`;`"
        )
    };
    let tail_expected = expected.iter().any(|x| x.starts_with("a comparison"));
    let before = &src[item_start..at];
    if tail_expected && expected.iter().any(formula_goes_on) {
        match what_follows(before) {
            Follows::Term => expected.retain(|x| !formula_goes_on(x)),
            Follows::Formula => expected.retain(|x| !term_goes_on(x)),
            Follows::Either => {}
        }
    }
    // Inside a bracketed term, neither a comparison nor `in` can follow a term.
    if tail_expected && in_term_bracket(before) {
        let tail = |x: &String| x == "`in`" || x.starts_with("a comparison") || x == "`==`";
        if expected.iter().any(|x| !tail(x) && !formula_goes_on(x)) {
            expected.retain(|x| !tail(x) && !formula_goes_on(x));
        }
    }
    // The grammar reads what a bracket holds as a formula, which may be a term.
    if expected == ["a formula"] && before.trim_end().ends_with('(') {
        expected[0] = "a formula or a term".into();
    }
    let found = token_at(src, at);
    let message = if expected.is_empty() {
        format!("unexpected {found}")
    } else {
        format!("expected {}", join_or(&expected))
    };
    let width = if at < src.len() {
        found_len(src, at)
    } else {
        0
    };
    let near = src[..at].trim_end();
    let wants_semi = expected.iter().any(|x| x == "`;`");
    let mut d = if wants_semi && src[near.len()..at].contains('\n') {
        // The `;` is missing at the end of the previous line: point there, not at the next item.
        Diagnostic::new(Code::Syntax, Span::new(near.len(), near.len()), message)
            .label("expected `;` here")
            .also(Span::new(at, at + width), format!("found {found}"))
    } else {
        Diagnostic::new(Code::Syntax, Span::new(at, at + width), message)
            .label(format!("found {found}"))
    };
    if wants_semi && !near.ends_with(';') && !near.ends_with('}') {
        d = d.help("items end with `;` (blocks with `}`)");
    }
    let word: String = src[at..]
        .chars()
        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
        .collect();
    // `forall d in uav always ...`: the set is fine, the `:` after it is missing.
    if expected.iter().any(|x| x == "`:`")
        && !word.is_empty()
        && !RESERVED.contains(&word.as_str())
        && !src[at + word.len()..].trim_start().starts_with(':')
    {
        let end = at + word.len();
        return Diagnostic::new(
            Code::Syntax,
            Span::new(end, end),
            "expected `:` after the quantifier's set",
        )
        .label("add `:` here")
        .help(format!("write `... in {word}: FORMULA`"));
    }
    // The same, where the error is already after the set (the furthest mark was the `:`, or
    // the `:` and what could continue a range `a..b`'s bound).
    let continues_bound = |x: &String| {
        ["`(`", "`[`", "`.`", "`..`"].contains(&x.as_str()) || x.contains("arithmetic operator")
    };
    if expected.iter().any(|x| x == "`:`")
        && expected.iter().all(|x| x == "`:`" || continues_bound(x))
    {
        let set: String = near
            .chars()
            .rev()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect();
        let set = if set.is_empty() {
            "SET".to_string()
        } else {
            set
        };
        return Diagnostic::new(
            Code::Syntax,
            Span::new(near.len(), near.len()),
            "expected `:` after the quantifier's set",
        )
        .label("add `:` here")
        .also(Span::new(at, at + width), format!("found {found}"))
        .help(format!("write `... in {set}: FORMULA`"));
    }
    if expected.iter().any(|x| x == "a name") && RESERVED.contains(&word.as_str()) {
        d = d.help(format!("`{word}` is a reserved word; choose another name"));
    }
    // `eventually(0, T) ...`: intervals are written with square brackets.
    let mut from = at.saturating_sub(40);
    while !src.is_char_boundary(from) {
        from += 1;
    }
    let before = &src[from..at];
    let temporal = ["always", "eventually", "until", "G", "F", "U"];
    if let Some(op) = temporal.iter().find(|op| {
        before.rfind(&format!("{op}(")).is_some_and(|i| {
            i == 0 || !before[..i].ends_with(|c: char| c.is_ascii_alphanumeric() || c == '_')
        })
    }) {
        d = d.help(format!(
            "intervals are written in square brackets: `{op}[a, b] ...`, not `{op}(a, b)`"
        ));
    }
    if found == "`==`" || found == "`!=`" || found == "`=`" {
        d = d.help("predicates compare with `<`, `<=`, `>`, `>=`; for equality use a band, e.g. `abs(a.x - 1) <= 0.05`");
    }
    d
}

fn join_or(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [a] => a.clone(),
        [init @ .., last] => format!("{} or {}", init.join(", "), last),
    }
}

fn found_len(src: &str, at: usize) -> usize {
    let rest = &src[at..];
    let word = rest
        .char_indices()
        .take_while(|(_, c)| c.is_ascii_alphanumeric() || *c == '_' || *c == '.')
        .last()
        .map_or(0, |(i, c)| i + c.len_utf8());
    if word > 0 {
        return word;
    }
    for op in ["<->", "->", "==", "!=", "<=", ">=", "&&", "||"] {
        if rest.starts_with(op) {
            return op.len();
        }
    }
    rest.chars().next().map_or(0, char::len_utf8)
}

fn token_at(src: &str, at: usize) -> String {
    if at >= src.len() {
        return "end of input".to_string();
    }
    let text = &src[at..at + found_len(src, at)];
    match text {
        "\n" | "\r" => "end of line".into(),
        t => format!("`{}`", t.escape_debug()),
    }
}

/// Lowering state: the offset of the parsed text in the file, and where problems go.
struct Lower<'d> {
    base: usize,
    diags: &'d mut Vec<Diagnostic>,
    /// How deep the node being built is nested (see [`MAX_DEPTH`]).
    depth: usize,
    /// Whether this item was already reported as nested too deep.
    too_deep: bool,
}

type P<'i> = Pair<'i, Rule>;

/// What stands for a formula nested too deep to build (its item is reported and rejected).
fn placeholder(span: Span) -> Formula {
    Formula {
        kind: FormulaKind::True,
        span,
    }
}

/// What stands for a term nested too deep to build.
fn expr_placeholder(span: Span) -> Expr {
    Expr {
        kind: ExprKind::Number {
            value: 0.0,
            unit: None,
        },
        span,
    }
}

/// What an `atom` of the grammar is (see `term_atom` there).
enum Atom<'i> {
    /// A term compared with another (`cmp_tail`) or asked `in` a region (`in_tail`).
    Compared(P<'i>, P<'i>),
    /// A bare name: a `let` formula.
    Name(P<'i>),
    /// A bare call: a macro.
    Macro(P<'i>),
    /// A bracketed formula.
    Bracketed(P<'i>),
    /// Any other bare term: not a formula.
    Term(P<'i>),
    /// `true`, `false` or a quantifier.
    Other(P<'i>),
}

/// The only child of `p`, if it has exactly one.
fn only_child(p: P) -> Option<P> {
    let mut it = p.into_inner();
    let only = it.next()?;
    it.next().is_none().then_some(only)
}

/// What a term (`expr`) consists of when it is a single primary, with no operator, sign or
/// field: the primary's alternative (a name, a call, a bracket, ...).
fn bare_primary(expr: P) -> Option<P> {
    // expr > sum > product > neg_term > postfix > primary > its alternative
    let mut p = expr;
    for _ in 0..6 {
        p = only_child(p)?;
    }
    Some(p)
}

/// The term a bracketed `formula` holds when it is only a term (no connective, temporal
/// operator, comparison or `in`).
fn bare_term(formula: P) -> Option<P> {
    // formula > imp_chain > or_chain > and_chain > until_chain > unary > atom > term_atom > expr
    let mut p = formula;
    for _ in 0..8 {
        p = only_child(p)?;
    }
    (p.as_rule() == Rule::expr).then_some(p)
}

impl Lower<'_> {
    /// Goes `by` levels deeper for the operands of a node at `span`; false (reported once per
    /// item) when that passes [`MAX_DEPTH`]. The caller restores `self.depth` after its
    /// operands, and builds a placeholder instead of them when false.
    fn deeper(&mut self, by: usize, span: Span) -> bool {
        self.depth += by;
        if self.depth <= MAX_DEPTH {
            return true;
        }
        if !self.too_deep {
            self.too_deep = true;
            self.diags.push(
                Diagnostic::new(
                    Code::NestingTooDeep,
                    span,
                    format!("operators nested more than {MAX_DEPTH} deep"),
                )
                .label("nesting passes the limit here")
                .help("split the formula into named parts with `let`, or write long sums and chains as smaller ones"),
            );
        }
        false
    }

    fn span(&self, p: &P) -> Span {
        let s = p.as_span();
        Span::new(self.base + s.start(), self.base + s.end())
    }

    fn ident(&self, p: P) -> Ident {
        debug_assert_eq!(p.as_rule(), Rule::ident);
        Ident {
            name: p.as_str().to_string(),
            span: self.span(&p),
        }
    }

    fn item(&mut self, p: P) -> Item {
        let span = self.span(&p);
        let rule = p.as_rule();
        let mut it = p.into_inner();
        let kw = it.next().expect("items start with a keyword");
        let kind = match rule {
            Rule::param_item => {
                let name = self.ident(it.next().unwrap());
                ItemKind::Param {
                    name,
                    value: self.expr(it.next().unwrap()),
                }
            }
            Rule::region_item => {
                let name = self.ident(it.next().unwrap());
                ItemKind::Region {
                    name,
                    shape: self.region_expr(it.next().unwrap()),
                }
            }
            Rule::agent_item => {
                let name = self.ident(it.next().unwrap());
                ItemKind::Agent {
                    name,
                    fields: it.map(|f| self.field(f)).collect(),
                }
            }
            Rule::fleet_item => {
                let name = self.ident(it.next().unwrap());
                let size = self.expr(it.next().unwrap());
                let mut it = it.peekable();
                let index = if it.peek().map(|p| p.as_rule()) == Some(Rule::fleet_index) {
                    let p = it.next().unwrap();
                    Some(self.ident(p.into_inner().next().unwrap()))
                } else {
                    None
                };
                ItemKind::Fleet {
                    name,
                    size,
                    index,
                    fields: it.map(|f| self.field(f)).collect(),
                }
            }
            Rule::planner_item => ItemKind::Planner {
                keyword: self.span(&kw),
                fields: it.map(|f| self.field(f)).collect(),
            },
            Rule::let_item => {
                let name = self.ident(it.next().unwrap());
                let mut next = it.next().unwrap();
                let params = if next.as_rule() == Rule::let_params {
                    let ps = next.into_inner().map(|i| self.ident(i)).collect();
                    next = it.next().unwrap();
                    Some(ps)
                } else {
                    None
                };
                ItemKind::Let {
                    name,
                    params,
                    body: self.formula(next),
                }
            }
            Rule::mission_item => ItemKind::Mission {
                keyword: self.span(&kw),
                body: self.formula(it.next().unwrap()),
            },
            r => unreachable!("not an item: {r:?}"),
        };
        Item { kind, span }
    }

    fn field(&mut self, p: P) -> Field {
        let span = self.span(&p);
        let inner = p.into_inner().next().unwrap();
        let rule = inner.as_rule();
        let mut it = inner.into_inner();
        let name = self.ident(it.next().unwrap());
        let kind = match rule {
            Rule::assign_field => {
                let v = it.next().unwrap().into_inner().next().unwrap();
                FieldKind::Assign(match v.as_rule() {
                    Rule::region_expr => Value::Region(self.region_expr(v)),
                    _ => Value::Expr(self.expr(v)),
                })
            }
            Rule::in_field => {
                it.next(); // `in`
                let region = self.region_ref(it.next().unwrap());
                let except = match it.next() {
                    Some(e) => e.into_inner().skip(1).map(|r| self.region_ref(r)).collect(),
                    None => Vec::new(),
                };
                FieldKind::In { region, except }
            }
            r => unreachable!("not a field: {r:?}"),
        };
        Field { name, kind, span }
    }

    fn region_expr(&mut self, p: P) -> RegionExpr {
        let span = self.span(&p);
        let inner = p.into_inner().next().unwrap();
        let shape = if inner.as_rule() == Rule::box_expr {
            ShapeKind::Box
        } else {
            ShapeKind::Ball
        };
        let mut it = inner.into_inner().skip(1);
        let a = self.expr(it.next().unwrap());
        let b = self.expr(it.next().unwrap());
        RegionExpr { shape, a, b, span }
    }

    fn region_ref(&mut self, p: P) -> RegionRef {
        let inner = p.into_inner().next().unwrap();
        match inner.as_rule() {
            Rule::ident => RegionRef::Name(self.ident(inner)),
            Rule::indexed => {
                let span = self.span(&inner);
                let mut it = inner.into_inner();
                let name = self.ident(it.next().unwrap());
                RegionRef::Indexed {
                    name,
                    index: Box::new(self.expr(it.next().unwrap())),
                    span,
                }
            }
            _ => RegionRef::Inline(self.region_expr(inner)),
        }
    }

    fn arg(&mut self, p: P) -> Arg {
        let inner = p.into_inner().next().unwrap();
        match inner.as_rule() {
            Rule::region_expr => Arg::Region(self.region_expr(inner)),
            _ => Arg::Expr(self.expr(inner)),
        }
    }

    // ------------------------------------------------------------ formulas

    fn formula(&mut self, p: P) -> Formula {
        debug_assert_eq!(p.as_rule(), Rule::formula);
        self.imp_chain(p.into_inner().next().unwrap())
    }

    fn imp_chain(&mut self, p: P) -> Formula {
        let span = self.span(&p);
        let children: Vec<P> = p.into_inner().collect();
        let k = children
            .iter()
            .filter(|c| c.as_rule() == Rule::imp_op)
            .count();
        let depth = self.depth;
        if !self.deeper(k, span) {
            self.depth = depth;
            return placeholder(span);
        }
        let mut operands = Vec::new();
        let mut ops = Vec::new();
        for c in children {
            match c.as_rule() {
                Rule::imp_op => ops.push(c.into_inner().next().unwrap().as_rule()),
                _ => operands.push(self.or_chain(c)),
            }
        }
        // Right associative: a -> b -> c is a -> (b -> c).
        let mut acc = operands.pop().unwrap();
        while let Some(lhs) = operands.pop() {
            let span = lhs.span.to(acc.span);
            let op = ops.pop().unwrap();
            let kind = if op == Rule::implies_op {
                FormulaKind::Implies(Box::new(lhs), Box::new(acc))
            } else {
                FormulaKind::Iff(Box::new(lhs), Box::new(acc))
            };
            acc = Formula { kind, span };
        }
        self.depth = depth;
        acc
    }

    fn nary(
        &mut self,
        p: P,
        sub: fn(&mut Self, P) -> Formula,
        make: fn(Vec<Formula>) -> FormulaKind,
    ) -> Formula {
        let span = self.span(&p);
        let children: Vec<P> = p
            .into_inner()
            .filter(|c| !matches!(c.as_rule(), Rule::or_op | Rule::and_op))
            .collect();
        let depth = self.depth;
        if !self.deeper(usize::from(children.len() > 1), span) {
            self.depth = depth;
            return placeholder(span);
        }
        let parts: Vec<Formula> = children.into_iter().map(|c| sub(self, c)).collect();
        self.depth = depth;
        if parts.len() == 1 {
            parts.into_iter().next().unwrap()
        } else {
            Formula {
                kind: make(parts),
                span,
            }
        }
    }

    fn or_chain(&mut self, p: P) -> Formula {
        self.nary(p, Self::and_chain, FormulaKind::Or)
    }

    fn and_chain(&mut self, p: P) -> Formula {
        self.nary(p, Self::until_chain, FormulaKind::And)
    }

    fn until_chain(&mut self, p: P) -> Formula {
        let span = self.span(&p);
        let children: Vec<P> = p.into_inner().collect();
        let depth = self.depth;
        if !self.deeper(children.len() / 2, span) {
            self.depth = depth;
            return placeholder(span);
        }
        let mut it = children.into_iter();
        let mut acc = self.unary(it.next().unwrap());
        let mut first_op: Option<Span> = None;
        while let Some(op) = it.next() {
            let op_span = self.span(&op);
            let interval = op.into_inner().find(|c| c.as_rule() == Rule::interval);
            let interval = interval.map(|i| self.interval(i));
            let rhs = self.unary(it.next().unwrap());
            if let Some(first) = first_op {
                self.diags.push(
                    Diagnostic::new(Code::UntilChain, op_span, "`until` is not associative")
                        .label("second `until` in a row")
                        .also(first, "first `until`")
                        .help("add parentheses: `(A U[a, b] B) U[c, d] C` or `A U[a, b] (B U[c, d] C)`"),
                );
            } else {
                first_op = Some(op_span);
            }
            let span = acc.span.to(rhs.span);
            acc = Formula {
                kind: FormulaKind::Until {
                    interval,
                    op_span,
                    lhs: Box::new(acc),
                    rhs: Box::new(rhs),
                },
                span,
            };
        }
        self.depth = depth;
        acc
    }

    fn unary(&mut self, p: P) -> Formula {
        let span = self.span(&p);
        let children: Vec<P> = p.into_inner().collect();
        let depth = self.depth;
        if !self.deeper(children.len() - 1, span) {
            self.depth = depth;
            return placeholder(span);
        }
        let mut prefixes = Vec::new();
        let mut atom = None;
        for c in children {
            match c.as_rule() {
                Rule::prefix_op => prefixes.push(c),
                _ => atom = Some(self.atom(c)),
            }
        }
        let mut acc = atom.unwrap();
        while let Some(op) = prefixes.pop() {
            let op_span = self.span(&op);
            let span = op_span.to(acc.span);
            let inner = op.into_inner().next().unwrap();
            let rule = inner.as_rule();
            let interval = inner.into_inner().find(|c| c.as_rule() == Rule::interval);
            let interval = interval.map(|i| self.interval(i));
            let body = Box::new(acc);
            let kind = match rule {
                Rule::not_op => FormulaKind::Not(body),
                Rule::always_op => FormulaKind::Always {
                    interval,
                    op_span,
                    body,
                },
                _ => FormulaKind::Eventually {
                    interval,
                    op_span,
                    body,
                },
            };
            acc = Formula { kind, span };
        }
        self.depth = depth;
        acc
    }

    fn interval(&mut self, p: P) -> Interval {
        let span = self.span(&p);
        let mut it = p.into_inner();
        let lo = self.expr(it.next().unwrap());
        let hi = self.expr(it.next().unwrap());
        Interval { lo, hi, span }
    }

    fn atom(&mut self, p: P) -> Formula {
        let inner = p.into_inner().next().unwrap();
        let shape = match inner.as_rule() {
            Rule::term_atom => {
                let mut it = inner.into_inner();
                let term = it.next().unwrap();
                match it.next() {
                    Some(tail) => Atom::Compared(term, tail),
                    None => match bare_primary(term.clone()) {
                        Some(p) if p.as_rule() == Rule::ident => Atom::Name(p),
                        Some(p) if p.as_rule() == Rule::call => Atom::Macro(p),
                        Some(p) if p.as_rule() == Rule::paren => Atom::Bracketed(p),
                        _ => Atom::Term(term),
                    },
                }
            }
            _ => Atom::Other(inner),
        };
        let span = match &shape {
            Atom::Compared(term, tail) => self.span(term).to(self.span(tail)),
            Atom::Name(p)
            | Atom::Macro(p)
            | Atom::Bracketed(p)
            | Atom::Term(p)
            | Atom::Other(p) => self.span(p),
        };
        let depth = self.depth;
        let leaf = match &shape {
            Atom::Name(_) | Atom::Bracketed(_) | Atom::Term(_) => true,
            Atom::Other(p) => matches!(p.as_rule(), Rule::kw_true | Rule::kw_false),
            Atom::Compared(..) | Atom::Macro(_) => false,
        };
        if !self.deeper(usize::from(!leaf), span) {
            self.depth = depth;
            return placeholder(span);
        }
        let f = self.atom_inner(shape, span);
        self.depth = depth;
        f
    }

    fn atom_inner(&mut self, shape: Atom, span: Span) -> Formula {
        let inner = match shape {
            Atom::Bracketed(p) => {
                // Keep the parentheses in the span: `!(d in U)` reads better than `!(d in U`.
                let mut f = self.formula(p.into_inner().next().unwrap());
                f.span = span;
                return f;
            }
            Atom::Name(p) => {
                return Formula {
                    kind: FormulaKind::Ref(self.ident(p)),
                    span,
                };
            }
            Atom::Macro(p) => {
                let mut it = p.into_inner();
                let name = self.ident(it.next().unwrap());
                let kind = FormulaKind::Call {
                    name,
                    args: it.map(|a| self.arg(a)).collect(),
                };
                return Formula { kind, span };
            }
            Atom::Term(term) => {
                // The built term's span: the pair's would take in the spaces after it.
                let at = self.expr(term).span;
                self.diags.push(
                    Diagnostic::new(Code::Syntax, at, "expected a formula, found a term")
                        .label("a term, not a formula")
                        .help("compare it (`<=`, `>=`, `<`, `>`, `==`, `!=`) or ask whether an agent is `in` a region"),
                );
                return placeholder(span);
            }
            Atom::Compared(term, tail) if tail.as_rule() == Rule::cmp_tail => {
                let lhs = self.expr(term);
                let mut it = tail.into_inner();
                let op_pair = it.next().unwrap();
                let op_span = self.span(&op_pair);
                let op = match op_pair.as_str() {
                    "<=" => CmpOp::Le,
                    ">=" => CmpOp::Ge,
                    "==" => CmpOp::Eq,
                    "!=" => CmpOp::Ne,
                    "<" => CmpOp::Lt,
                    _ => CmpOp::Gt,
                };
                let rhs = self.expr(it.next().unwrap());
                return Formula {
                    kind: FormulaKind::Pred {
                        lhs,
                        op,
                        op_span,
                        rhs,
                    },
                    span,
                };
            }
            Atom::Compared(term, tail) => {
                let agent = self.expr(term);
                let mut it = tail.into_inner();
                it.next(); // `in`
                let kind = FormulaKind::In {
                    agent,
                    region: self.region_ref(it.next().unwrap()),
                };
                return Formula { kind, span };
            }
            Atom::Other(p) => p,
        };
        let kind = match inner.as_rule() {
            Rule::kw_true => FormulaKind::True,
            Rule::kw_false => FormulaKind::False,
            Rule::quantifier => {
                let mut it = inner.into_inner();
                let quant = match it.next().unwrap().into_inner().next().unwrap().as_rule() {
                    Rule::kw_forall => Quant::Forall,
                    _ => Quant::Exists,
                };
                let b = it.next().unwrap().into_inner().next().unwrap();
                let binder = match b.as_rule() {
                    Rule::pair_binder => {
                        let mut bi = b.into_inner().skip(1);
                        let x = self.ident(bi.next().unwrap());
                        Binder::Pair(x, self.ident(bi.next().unwrap()))
                    }
                    _ => Binder::One(self.ident(b)),
                };
                it.next(); // `in`
                let s = it.next().unwrap().into_inner().next().unwrap();
                let set = match s.as_rule() {
                    Rule::kw_agents => SetExpr::All(self.span(&s)),
                    Rule::ident => SetExpr::Fleet(self.ident(s)),
                    Rule::range_set => {
                        let sp = self.span(&s);
                        let mut r = s.into_inner();
                        let lo = self.expr(r.next().unwrap());
                        let hi = self.expr(r.next().unwrap());
                        SetExpr::Range(Box::new(lo), Box::new(hi), sp)
                    }
                    _ => {
                        let sp = self.span(&s);
                        SetExpr::Literal(s.into_inner().map(|e| self.expr(e)).collect(), sp)
                    }
                };
                let body = Box::new(self.formula(it.next().unwrap()));
                FormulaKind::Quant {
                    quant,
                    binder,
                    set,
                    body,
                }
            }
            r => unreachable!("not an atom: {r:?}"),
        };
        Formula { kind, span }
    }

    // ------------------------------------------------------------ terms

    fn expr(&mut self, p: P) -> Expr {
        debug_assert_eq!(p.as_rule(), Rule::expr);
        self.binary(p.into_inner().next().unwrap())
    }

    /// `sum` and `product`: left-associative chains.
    fn binary(&mut self, p: P) -> Expr {
        let span = self.span(&p);
        let children: Vec<P> = p.into_inner().collect();
        let depth = self.depth;
        if !self.deeper(children.len() / 2, span) {
            self.depth = depth;
            return expr_placeholder(span);
        }
        let mut it = children.into_iter();
        let first = it.next().unwrap();
        let mut acc = self.operand(first);
        while let Some(op) = it.next() {
            let op_span = self.span(&op);
            let op = match op.as_str() {
                "+" => BinOp::Add,
                "-" => BinOp::Sub,
                "*" => BinOp::Mul,
                _ => BinOp::Div,
            };
            let rhs = self.operand(it.next().unwrap());
            let span = acc.span.to(rhs.span);
            acc = Expr {
                kind: ExprKind::Binary {
                    op,
                    op_span,
                    lhs: Box::new(acc),
                    rhs: Box::new(rhs),
                },
                span,
            };
        }
        self.depth = depth;
        acc
    }

    fn operand(&mut self, p: P) -> Expr {
        match p.as_rule() {
            Rule::product => self.binary(p),
            Rule::neg_term => self.neg_term(p),
            r => unreachable!("not an operand: {r:?}"),
        }
    }

    fn neg_term(&mut self, p: P) -> Expr {
        let span = self.span(&p);
        let children: Vec<P> = p.into_inner().collect();
        let depth = self.depth;
        if !self.deeper(children.len() - 1, span) {
            self.depth = depth;
            return expr_placeholder(span);
        }
        let mut negs = Vec::new();
        let mut acc = None;
        for c in children {
            match c.as_rule() {
                Rule::neg => negs.push(self.span(&c)),
                _ => acc = Some(self.postfix(c)),
            }
        }
        let mut acc = acc.unwrap();
        while let Some(n) = negs.pop() {
            let span = n.to(acc.span);
            acc = Expr {
                kind: ExprKind::Neg(Box::new(acc)),
                span,
            };
        }
        self.depth = depth;
        acc
    }

    fn postfix(&mut self, p: P) -> Expr {
        let span = self.span(&p);
        let children: Vec<P> = p.into_inner().collect();
        let depth = self.depth;
        // One for the primary (a call or a vector holds operands), one per field.
        if !self.deeper(children.len(), span) {
            self.depth = depth;
            return expr_placeholder(span);
        }
        let mut it = children.into_iter();
        let mut acc = self.primary(it.next().unwrap());
        for a in it {
            let span = acc.span.to(self.span(&a));
            let field = self.ident(a.into_inner().next().unwrap());
            acc = Expr {
                kind: ExprKind::Field {
                    base: Box::new(acc),
                    field,
                },
                span,
            };
        }
        self.depth = depth;
        acc
    }

    fn primary(&mut self, p: P) -> Expr {
        let inner = p.into_inner().next().unwrap();
        let span = self.span(&inner);
        let kind = match inner.as_rule() {
            Rule::quantity => {
                let mut it = inner.into_inner();
                let num = it.next().unwrap();
                let value: f64 = num.as_str().parse().unwrap_or(f64::INFINITY);
                let value = if value.is_finite() {
                    value
                } else {
                    self.diags.push(
                        Diagnostic::new(Code::NumberRange, span, "number is too large")
                            .label("does not fit a 64-bit float"),
                    );
                    0.0
                };
                let unit = it.next().map(|u| {
                    if u.as_str() == "ms" {
                        Unit::Ms
                    } else {
                        Unit::S
                    }
                });
                ExprKind::Number { value, unit }
            }
            Rule::ident => ExprKind::Name(self.ident(inner)),
            Rule::paren => {
                let f = inner.into_inner().next().unwrap();
                return match bare_term(f.clone()) {
                    Some(term) => self.expr(term),
                    None => {
                        let at = self.span(&f);
                        let at = Span::new(at.start, at.start + f.as_str().trim_end().len());
                        self.diags.push(
                            Diagnostic::new(Code::Syntax, at, "expected a term, found a formula")
                                .label("a formula, not a term")
                                .help("formulas combine with `&&`, `||`, `!` and temporal operators; arithmetic and comparisons take terms"),
                        );
                        expr_placeholder(span)
                    }
                };
            }
            Rule::vector => ExprKind::Vector(inner.into_inner().map(|e| self.expr(e)).collect()),
            Rule::indexed => {
                let mut it = inner.into_inner();
                let name = self.ident(it.next().unwrap());
                ExprKind::Index {
                    name,
                    index: Box::new(self.expr(it.next().unwrap())),
                }
            }
            Rule::call => {
                let mut it = inner.into_inner();
                let name = self.ident(it.next().unwrap());
                ExprKind::Call {
                    name,
                    args: it.map(|a| self.arg(a)).collect(),
                }
            }
            r => unreachable!("not a primary: {r:?}"),
        };
        Expr { kind, span }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both readings of a file: the same items, names of broken items and diagnostics.
    fn same_both_ways(src: &str) {
        let a = parse_with(src, true);
        let b = parse_with(src, false);
        assert_eq!(a.file, b.file, "trees differ for:\n{src}");
        assert_eq!(a.broken, b.broken, "broken items differ for:\n{src}");
        let render = |p: &Parsed| format!("{:?}", p.diagnostics);
        assert_eq!(render(&a), render(&b), "diagnostics differ for:\n{src}");
    }

    #[test]
    fn conjunct_reading_builds_the_whole_item_tree() {
        let head = "region G = box([0, 0, 0], [1, 1, 1]);\nagent a { start = [0, 0, 0]; }\n";
        let missions = [
            "mission a in G && !(a in G);",
            "mission a in G&&a.x>0 and  a.y < 1 /* c */ ;",
            "mission // c\n  a in G && // between\n a.x > 0\n\n ;",
            "mission a in G && a.x > 0 || a.y > 0;",
            "mission a in G && a.x > 0 -> a.y > 0;",
            "mission a in G && (a.x > 0 || a.y > 0) && always[0, 1] a in G U[0, 1] a.z > 0;",
            "mission a in G && a.x > 0 U[0, 1] a.y > 0 U[0, 1] a.z > 0;",
            "mission forall d in agents: d in G && d.x > 0;",
            "mission a in G && ;",
            "mission a in G && a.x >;",
            "mission a in G && a.x > 0",
            "mission a in G;",
            "mission a in G && a.x > 0; mission a.y > 0 && a in G;",
            "mission a in G && G[0, 1] F[0, 2] a.x > 0 && true && false;",
        ];
        for m in missions {
            same_both_ways(&format!("{head}{m}\n"));
        }
        // The conjunct reading is taken where it applies, and only there (called directly,
        // so under the parse turn `parse_with` takes).
        let turn = PARSE_TURN.lock().unwrap_or_else(|e| e.into_inner());
        let mut d = Vec::new();
        assert!(mission_by_conjuncts(" mission a in G && a.x > 0 ;", 0, &mut d).is_some());
        assert!(mission_by_conjuncts("mission a in G;", 0, &mut d).is_none());
        assert!(mission_by_conjuncts("mission a in G && a.x > 0 || a.y > 0;", 0, &mut d).is_none());
        assert!(mission_by_conjuncts("let m = a in G && a.x > 0;", 0, &mut d).is_none());
        let long: Vec<String> = (0..200).map(|i| format!("a.x <= {i}")).collect();
        let long = format!("mission {};", long.join(" && "));
        let (item, end) = mission_by_conjuncts(&long, 0, &mut d).unwrap();
        assert_eq!(end, long.len());
        assert!(
            matches!(item.kind, ItemKind::Mission { body: Formula { kind: FormulaKind::And(ref v), .. }, .. } if v.len() == 200)
        );
        assert!(d.is_empty());
        drop(turn);
        // Long chains: batches of 65 conjuncts, a broken conjunct or an `||` in any batch.
        for n in [63, 64, 65, 66, 127, 128, 129, 130, 131, 200] {
            let chain: Vec<String> = (0..n).map(|i| format!("a.x <= {i}")).collect();
            same_both_ways(&format!("{head}mission {};\n", chain.join(" && ")));
            for at in [0, 1, 7, 8, 9, 62, 63, 64, 65, n - 1] {
                let mut broken = chain.clone();
                broken[at.min(n - 1)] = "a.x <=".into();
                same_both_ways(&format!("{head}mission {};\n", broken.join(" && ")));
                let mut or = chain.clone();
                or[at.min(n - 1)] = "a.x <= 1 || a.y > 2".into();
                same_both_ways(&format!("{head}mission {};\n", or.join(" && ")));
            }
        }
        // Nested right at and past the operator limit, inside the second conjunct.
        for n in [MAX_DEPTH - 2, MAX_DEPTH - 1, MAX_DEPTH, MAX_DEPTH + 1] {
            let deep = format!("mission a in G && {}a in G;", "!".repeat(n));
            same_both_ways(&format!("{head}{deep}\n"));
        }
        for spec in [
            include_str!("../../specs/reach_avoid.stl"),
            include_str!("../../specs/reach_avoid_until.stl"),
            include_str!("../../specs/surveillance.stl"),
        ] {
            same_both_ways(spec);
        }
    }

    /// pest's rule calls for parsing `text` as `rule` (to its end or to its error), found by
    /// bisecting pest's call limit: the smallest limit that does not stop the parse.
    fn rule_calls(rule: Rule, text: &str) -> usize {
        let _turn = PARSE_TURN.lock().unwrap_or_else(|e| e.into_inner());
        let stopped = |limit: usize| {
            pest::set_call_limit(std::num::NonZeroUsize::new(limit));
            let r = fast_parse(rule, text);
            pest::set_call_limit(None);
            matches!(r, Err(e) if matches!(&e.variant,
                pest::error::ErrorVariant::CustomError { message } if message.contains("limit")))
        };
        let (mut lo, mut hi) = (1, 1usize << 40);
        assert!(!stopped(hi), "{text}");
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if stopped(mid) { lo = mid + 1 } else { hi = mid }
        }
        lo
    }

    #[test]
    fn a_broken_conjunct_is_not_parsed_again_for_every_place_left_in_its_batch() {
        // `{, 63}` in the grammar was 63 optionals in a row: a deep broken conjunct after an
        // `&&` was parsed 63 more times (1.0 s for 100 open brackets, 14x the whole-item
        // reading: 18.2 M rule calls against 0.29 M). Now a batch costs about one.
        for tail in ["o-deep\nagent b { start = [1, 2]; }\n", "a.x > 0;\n"] {
            let body = format!("a.x > 0 && {}{tail}", "(".repeat(60));
            let batch = rule_calls(Rule::conjuncts, &body);
            let whole = rule_calls(Rule::next_item, &format!("mission {body}"));
            assert!(
                batch <= 2 * whole,
                "{batch} > 2 x {whole} rule calls for {body}"
            );
        }
    }

    #[test]
    fn parsing_is_linear_in_bracket_depth() {
        // With a rule per kind of atom (a comparison, `in`, a macro, a bracketed formula), each
        // level of brackets was read again by each: rule calls grew 4x when the depth doubled.
        let open = |n: usize| "(".repeat(n);
        let close = |n: usize| ")".repeat(n);
        let texts: [&dyn Fn(usize) -> String; 5] = [
            &|n| format!("mission {}o-deep\nagent b {{ start = [1, 2]; }}\n", open(n)),
            &|n| format!("mission {}a.x > 0{};", open(n), close(n)),
            &|n| format!("mission {}a.x{} > 0;", open(n), close(n)),
            &|n| format!("mission a.x > {}0{};", open(n), close(n)),
            &|n| {
                format!(
                    "mission a in G && {}!(a in G) U[0, 1] a.x - 1 >= 0{};",
                    open(n),
                    close(n)
                )
            },
        ];
        for text in texts {
            let (small, large) = (
                rule_calls(Rule::next_item, &text(100)),
                rule_calls(Rule::next_item, &text(200)),
            );
            assert!(
                large * 10 <= small * 25,
                "{small} -> {large} rule calls for\n{}",
                text(100)
            );
        }
    }

    #[test]
    fn what_may_follow_a_term_is_read_from_the_text_before_the_error() {
        use Follows::*;
        for (before, want) in [
            ("mission a.x", Term),
            ("mission a.x + p", Term),
            ("mission 2s", Term),
            ("mission 2", Term),
            ("mission 0.5", Term),
            ("mission uav[1]", Term),
            ("mission -(a.x)", Term),
            ("mission reach", Either),
            ("mission reach(G, a)", Either),
            ("mission !reach(G)  // c\n  ", Either),
            ("mission x -> reach", Either),
            ("mission (a.x)", Either),
            ("mission (a in G)", Formula),
            ("mission eventually[0, 2] (a in G) /* c */ ", Formula),
            ("mission ((a in G) && (b in G))", Formula),
        ] {
            let _turn = PARSE_TURN.lock().unwrap_or_else(|e| e.into_inner());
            assert_eq!(what_follows(before), want, "{before}");
        }
        for (before, want) in [
            ("mission a.x > (0", true),
            ("mission a.x > ((0", true),
            ("mission dist(a, (b", true),
            ("region G = box((1", true),
            ("param p = (1", true),
            ("mission [1, (2", true),
            ("mission (a.x", false),
            ("mission a in G && (b", false),
            ("mission !(b", false),
            ("mission always[0, 1] (b", false),
            ("let m = (a", false),
            ("mission (a.x) > (1) && (b", false),
        ] {
            assert_eq!(in_term_bracket(before), want, "{before}");
        }
    }

    #[test]
    fn conjunct_reading_agrees_on_every_fixture() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures");
        let mut seen = 0;
        for sub in ["bad", "fuzz_sources"] {
            for e in std::fs::read_dir(format!("{dir}/{sub}")).unwrap() {
                let path = e.unwrap().path();
                if path.extension().is_some_and(|x| x == "stl")
                    && let Ok(src) = std::fs::read_to_string(&path)
                {
                    same_both_ways(&src);
                    seen += 1;
                }
            }
        }
        assert!(seen > 20, "only {seen} fixtures read");
    }
}
