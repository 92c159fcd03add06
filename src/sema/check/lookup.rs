//! Name lookup and the common diagnostics (unknown names with suggestions, wrong kinds).

use super::*;

impl<'a> Checker<'a> {
    pub(super) fn lookup(&self, name: &str, env: &Env) -> Option<Result<Binding, Global>> {
        if let Some((_, b)) = env.iter().rev().find(|(n, _)| n == name) {
            return Some(Ok(*b));
        }
        self.globals.get(name).map(|(g, _)| Err(*g))
    }

    pub(super) fn unknown(&mut self, id: &Ident, env: &Env, what: &str) {
        if self.broken.contains(&id.name) {
            return;
        }
        // Names only: built-in functions are suggested for calls (`unknown function`), and
        // `Tmax` is not a misspelt `max`.
        let locals = env.iter().map(|(n, _)| n.as_str());
        let globals = self.globals.keys().copied();
        let names: Vec<&str> = locals.chain(globals).collect();
        let mut d = Diagnostic::new(
            Code::UnknownName,
            id.span,
            format!("unknown name `{}`", id.name),
        )
        .label(format!("no {what} has this name"));
        if let Some(s) = suggest(&id.name, names.iter().copied()) {
            d = d.help(format!("did you mean `{s}`?"));
        }
        self.push(d);
    }

    pub(super) fn wrong_kind(
        &mut self,
        span: Span,
        found: &str,
        expected: &str,
        help: Option<String>,
    ) {
        let mut d = Diagnostic::new(
            Code::WrongKind,
            span,
            format!("expected {expected}, found {found}"),
        )
        .label(format!("this is {found}"));
        if let Some(h) = help {
            d = d.help(h);
        }
        self.push(d);
    }

    pub(super) fn binding_kind(b: Binding) -> &'static str {
        match b {
            Binding::Agent(_) => "an agent",
            Binding::Region(_) => "a region",
            Binding::Number(_) => "a number",
            Binding::Poison => "an invalid value",
        }
    }
}
