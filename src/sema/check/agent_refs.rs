//! Agent references inside formulas: `uav[i]`, quantifier variables, agent sets.

use super::*;

impl<'a> Checker<'a> {
    /// Resolves an agent reference: a name, a bound variable or `fleet[i]`.
    pub(super) fn agent_ref(
        &mut self,
        e: &'a ast::Expr,
        env: &Env,
        param: Option<(&Ident, Span)>,
    ) -> Option<AgentId> {
        let kind_error =
            |this: &mut Self, span: Span, found: &str, help: Option<String>| match param {
                Some((p, first)) => this.arg_kind_error(span, found, ParamKind::Agent, p, first),
                None => this.wrong_kind(span, found, "an agent", help),
            };
        match &e.kind {
            ExprKind::Name(id) => match self.lookup(&id.name, env) {
                Some(Ok(Binding::Agent(a))) => Some(a),
                Some(Ok(Binding::Poison)) => None,
                Some(Ok(b)) => {
                    kind_error(self, id.span, Self::binding_kind(b), None);
                    None
                }
                Some(Err(Global::Agent(a))) if a != AgentId(usize::MAX) => Some(a),
                Some(Err(Global::Agent(_))) => None,
                Some(Err(Global::Fleet(_))) => {
                    let help = format!(
                        "name one member, `{0}[1]`, or quantify: `forall d in {0}: ...`",
                        id.name
                    );
                    kind_error(self, id.span, "a fleet", Some(help));
                    None
                }
                Some(Err(g)) => {
                    kind_error(self, id.span, g.kind(), None);
                    None
                }
                None => {
                    self.unknown(id, env, "agent");
                    None
                }
            },
            ExprKind::Index { name, index } => {
                let fid = match self.lookup(&name.name, env) {
                    Some(Err(Global::Fleet(f))) if f != usize::MAX => f,
                    Some(Err(Global::Fleet(_))) => return None,
                    Some(Ok(Binding::Poison)) => return None,
                    Some(Ok(b)) => {
                        self.wrong_kind(name.span, Self::binding_kind(b), "a fleet", None);
                        return None;
                    }
                    Some(Err(g)) => {
                        self.wrong_kind(
                            name.span,
                            g.kind(),
                            "a fleet",
                            Some("only fleet members are written `NAME[i]`".into()),
                        );
                        return None;
                    }
                    None => {
                        self.unknown(name, env, "fleet");
                        return None;
                    }
                };
                let i = self.constant(index, env)?;
                let fleet = &self.fleets[fid];
                if !is_int(i) || i < 1.0 || i > fleet.size as f64 {
                    let (fname, size) = (fleet.name.clone(), fleet.size);
                    self.push(
                        Diagnostic::new(
                            Code::IndexOutOfRange,
                            index.span,
                            format!("`{fname}` has no member {i}"),
                        )
                        .label(format!("members are {fname}[1] .. {fname}[{size}]"))
                        .note(
                            "with `--agents`, the fleet size is the one given on the command line",
                        ),
                    );
                    return None;
                }
                Some(AgentId(fleet.first + i.round() as usize - 1))
            }
            _ => {
                kind_error(self, e.span, "a term", None);
                None
            }
        }
    }

    /// What a quantifier ranges over: agents, or the integers of a range.
    pub(super) fn set(&mut self, s: &'a ast::SetExpr, env: &Env) -> Option<Vec<Binding>> {
        let agents = |ids: Vec<AgentId>| ids.into_iter().map(Binding::Agent).collect();
        match s {
            ast::SetExpr::All(_) => Some(agents((0..self.agents.len()).map(AgentId).collect())),
            ast::SetExpr::Range(lo, hi, span) => {
                let (a, b) = (self.constant(lo, env), self.constant(hi, env));
                let (a, b) = (a?, b?);
                for (v, e) in [(a, lo), (b, hi)] {
                    if v.fract() != 0.0 || v.abs() > MAX_RANGE as f64 {
                        self.push(
                            Diagnostic::new(
                                Code::BadRange,
                                e.span,
                                format!("a range's bounds must be whole numbers, not {v}"),
                            )
                            .label("not a whole number")
                            .help(format!(
                                "`forall i in 1..n` runs i over 1, 2, ..., n; its bounds are \
                                 integers of at most {MAX_RANGE} in size"
                            )),
                        );
                        return None;
                    }
                }
                if b - a + 1.0 > MAX_RANGE as f64 {
                    self.push(
                        Diagnostic::new(
                            Code::BadRange,
                            *span,
                            format!("the range {a}..{b} has {} values", b - a + 1.0),
                        )
                        .label("too many values")
                        .help(format!("a range has at most {MAX_RANGE} values")),
                    );
                    return None;
                }
                // (b < a: no values; `forall` over it is true, `exists` false)
                Some(
                    (a as i64..=b as i64)
                        .map(|i| Binding::Number(i as f64))
                        .collect(),
                )
            }
            ast::SetExpr::Fleet(id) => match self.lookup(&id.name, env) {
                Some(Err(Global::Fleet(f))) if f != usize::MAX => {
                    let fl = &self.fleets[f];
                    Some(agents(
                        (fl.first..fl.first + fl.size).map(AgentId).collect(),
                    ))
                }
                Some(Err(Global::Fleet(_))) | Some(Ok(Binding::Poison)) => None,
                Some(Ok(b)) => {
                    self.wrong_kind(id.span, Self::binding_kind(b), "a fleet", None);
                    None
                }
                Some(Err(g)) => {
                    let help = Some(format!(
                        "for a set of named agents write `{{{}, ...}}`",
                        id.name
                    ));
                    self.wrong_kind(id.span, g.kind(), "a fleet", help);
                    None
                }
                None => {
                    self.unknown(id, env, "fleet");
                    None
                }
            },
            ast::SetExpr::Literal(items, _) => {
                let ids: Vec<Option<AgentId>> =
                    items.iter().map(|e| self.agent_ref(e, env, None)).collect();
                ids.into_iter().collect::<Option<Vec<_>>>().map(agents)
            }
        }
    }
}
