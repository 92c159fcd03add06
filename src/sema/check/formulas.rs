//! Formulas: temporal operators and intervals, quantifiers, membership, predicates.

use super::*;

impl<'a> Checker<'a> {
    pub(super) fn grow(&mut self, by: usize, span: Span) -> bool {
        self.nodes += by;
        if self.nodes > MAX_FORMULA_NODES && !self.too_large {
            self.too_large = true;
            self.push(
                Diagnostic::new(
                    Code::FormulaTooLarge,
                    span,
                    format!("the expanded formula has more than {MAX_FORMULA_NODES} nodes"),
                )
                .label("expanding this makes it too large")
                .help("use fewer agents, or fewer nested quantifiers"),
            );
        }
        !self.too_large
    }

    pub(super) fn interval(
        &mut self,
        iv: &'a Option<ast::Interval>,
        op: Span,
        env: &Env,
    ) -> Option<(f64, f64)> {
        let Some(iv) = iv else {
            self.push(
                Diagnostic::new(
                    Code::UnboundedInterval,
                    op,
                    "temporal operator without an interval",
                )
                .label("needs `[a, b]`")
                .help("STL operators here are bounded: write e.g. `always[0, 8]`"),
            );
            return None;
        };
        for bound in [&iv.lo, &iv.hi] {
            if let ExprKind::Name(id) = &bound.kind {
                if INFINITY_NAMES.contains(&id.name.as_str())
                    && self.lookup(&id.name, env).is_none()
                {
                    self.push(
                        Diagnostic::new(
                            Code::UnboundedInterval,
                            bound.span,
                            "interval bounds must be finite",
                        )
                        .label("unbounded")
                        .help("give a finite bound; the mission horizon must be finite to plan"),
                    );
                    return None;
                }
            }
        }
        let lo = self.time(&iv.lo, env);
        let hi = self.time(&iv.hi, env);
        let (lo, hi) = (lo?, hi?);
        if lo < 0.0 || hi < 0.0 {
            let at = if lo < 0.0 { iv.lo.span } else { iv.hi.span };
            self.push(
                Diagnostic::new(
                    Code::NegativeInterval,
                    at,
                    "interval bounds must not be negative",
                )
                .label(format!("{} s", if lo < 0.0 { lo } else { hi }))
                .help("time runs forward: intervals are `[a, b]` with 0 <= a <= b"),
            );
            return None;
        }
        if lo > hi {
            self.push(
                Diagnostic::new(
                    Code::ReversedInterval,
                    iv.span,
                    format!("interval [{lo}, {hi}] is reversed"),
                )
                .label("lower bound exceeds upper bound")
                .help(format!("did you mean `[{hi}, {lo}]`?")),
            );
            return None;
        }
        if self.planner_ok {
            let dt = self.planner.dt;
            let off: Vec<(f64, Span)> = [(lo, iv.lo.span), (hi, iv.hi.span)]
                .into_iter()
                .filter(|(v, _)| !is_int(v / dt))
                .collect();
            if let Some(&(v, span)) = off.first() {
                let below = (v / dt).floor() * dt;
                self.push(
                    Diagnostic::new(
                        Code::IntervalOffGrid,
                        span,
                        format!("interval bound {v} s is not a multiple of dt = {dt} s"),
                    )
                    .label("between two samples")
                    .help(format!(
                        "the interval covers only the samples inside it; write {} or {} to say so",
                        super::print::num(below),
                        super::print::num(below + dt)
                    )),
                );
            }
        }
        Some((lo, hi))
    }

    /// Goes one level deeper; false (reported once) past [`MAX_DEPTH`], which macro
    /// expansion can reach although every body is shallow.
    pub(super) fn enter(&mut self, span: Span) -> bool {
        self.depth += 1;
        if self.depth <= MAX_DEPTH {
            return true;
        }
        self.depth -= 1;
        if !self.too_deep {
            self.too_deep = true;
            self.push(
                Diagnostic::new(
                    Code::NestingTooDeep,
                    span,
                    format!("operators nested more than {MAX_DEPTH} deep once macros are expanded"),
                )
                .label("nesting passes the limit here")
                .help("macros that call each other in a long chain nest their bodies; use fewer levels"),
            );
        }
        false
    }

    pub(super) fn formula(&mut self, f: &'a ast::Formula, env: &mut Env) -> Formula {
        if !self.enter(f.span) {
            return fml(FormulaKind::True, f.span);
        }
        let out = self.formula_inner(f, env);
        self.depth -= 1;
        out
    }

    pub(super) fn formula_inner(&mut self, f: &'a ast::Formula, env: &mut Env) -> Formula {
        let span = f.span;
        let bad = fml(FormulaKind::True, span);
        if !self.grow(1, span) {
            return bad;
        }
        let kind = match &f.kind {
            AF::True => FormulaKind::True,
            AF::False => FormulaKind::False,
            AF::Ref(id) => return self.use_let(id, &[], span, env, false),
            AF::Call { name, args } => return self.use_let(name, args, span, env, true),
            AF::Pred {
                lhs,
                op,
                op_span,
                rhs,
            } => {
                let l = self.term(lhs, env);
                let r = self.term(rhs, env);
                let op = match op {
                    ast::CmpOp::Ge | ast::CmpOp::Gt => Cmp::Ge,
                    ast::CmpOp::Le | ast::CmpOp::Lt => Cmp::Le,
                    ast::CmpOp::Eq | ast::CmpOp::Ne => {
                        let sym = if *op == ast::CmpOp::Eq { "==" } else { "!=" };
                        self.push(
                            Diagnostic::new(
                                Code::EqualityPredicate,
                                *op_span,
                                format!("`{sym}` is not a predicate"),
                            )
                            .label("exact (in)equality of real signals has no useful robustness")
                            .help(if sym == "==" {
                                "use a tolerance band, e.g. `abs(a - b) <= 0.05`"
                            } else {
                                "use a margin, e.g. `abs(a - b) >= 0.05`"
                            }),
                        );
                        return bad;
                    }
                };
                match (l, r) {
                    (Val::Scalar(lhs), Val::Scalar(rhs)) => FormulaKind::Pred { lhs, op, rhs },
                    (Val::Error, _) | (_, Val::Error) => return bad,
                    (l, r) => {
                        let at = if matches!(l, Val::Vector(_)) {
                            lhs.span
                        } else {
                            rhs.span
                        };
                        let _ = r;
                        self.push(
                            Diagnostic::new(Code::TypeMismatch, at, "cannot compare a vector")
                                .label("a vector")
                                .help("compare a number: `norm(...)`, `norm_inf(...)` or a component such as `.x`"),
                        );
                        return bad;
                    }
                }
            }
            AF::In { agent, region } => {
                let a = self.agent_ref(agent, env, None);
                let r = self.region(region, env);
                match (a, r) {
                    (Some(agent), Some(region)) => FormulaKind::In { agent, region },
                    _ => return bad,
                }
            }
            AF::Not(a) => FormulaKind::Not(Box::new(self.formula(a, env))),
            AF::And(xs) => {
                let parts = xs.iter().map(|x| self.formula(x, env)).collect();
                FormulaKind::And(flatten(parts, true))
            }
            AF::Or(xs) => {
                let parts = xs.iter().map(|x| self.formula(x, env)).collect();
                FormulaKind::Or(flatten(parts, false))
            }
            AF::Implies(a, b) => FormulaKind::Implies(
                Box::new(self.formula(a, env)),
                Box::new(self.formula(b, env)),
            ),
            AF::Iff(a, b) => FormulaKind::Iff(
                Box::new(self.formula(a, env)),
                Box::new(self.formula(b, env)),
            ),
            AF::Always {
                interval,
                op_span,
                body,
            }
            | AF::Eventually {
                interval,
                op_span,
                body,
            } => {
                let iv = self.interval(interval, *op_span, env);
                let body = Box::new(self.formula(body, env));
                let Some((lo, hi)) = iv else { return bad };
                if matches!(f.kind, AF::Always { .. }) {
                    FormulaKind::Always { lo, hi, body }
                } else {
                    FormulaKind::Eventually { lo, hi, body }
                }
            }
            AF::Until {
                interval,
                op_span,
                lhs,
                rhs,
            } => {
                let iv = self.interval(interval, *op_span, env);
                let lhs = Box::new(self.formula(lhs, env));
                let rhs = Box::new(self.formula(rhs, env));
                let Some((lo, hi)) = iv else { return bad };
                FormulaKind::Until { lo, hi, lhs, rhs }
            }
            AF::Quant {
                quant,
                binder,
                set,
                body,
            } => {
                let Some(members) = self.set(set, env) else {
                    // Check the body once with the variable unknown, for the other problems.
                    let names: Vec<&Ident> = match binder {
                        ast::Binder::One(x) => vec![x],
                        ast::Binder::Pair(x, y) => vec![x, y],
                    };
                    for n in &names {
                        env.push((n.name.clone(), Binding::Poison));
                    }
                    let _ = self.formula(body, env);
                    env.truncate(env.len() - names.len());
                    return bad;
                };
                let vars: Vec<&Ident> = match binder {
                    ast::Binder::One(x) => vec![x],
                    ast::Binder::Pair(x, y) => {
                        if x.name == y.name {
                            self.push(
                                Diagnostic::new(
                                    Code::DuplicateDefinition,
                                    y.span,
                                    format!("`{}` is bound twice", y.name),
                                )
                                .label("same name as the first of the pair")
                                .also(x.span, "first")
                                .help("name the two members differently: `pair (a, b)`"),
                            );
                            return bad;
                        }
                        vec![x, y]
                    }
                };
                for v in &vars {
                    if self.globals.contains_key(v.name.as_str()) {
                        self.shadow_warning(v);
                    }
                }
                let n = members.len();
                let indices = matches!(set, ast::SetExpr::Range(..));
                let count = if vars.len() == 1 {
                    n
                } else {
                    n * n.saturating_sub(1) / 2
                };
                // The members (or pairs, in the order (1,2), (1,3), .., (2,3), ...), made as
                // they are needed.
                let tuples = (0..n).flat_map(|i| {
                    let single = vars.len() == 1;
                    let from = if single { i } else { i + 1 };
                    let to = if single { i + 1 } else { n };
                    (from..to).map(move |j| (i, j))
                });
                let mut parts = Vec::new();
                let errors_before = self.diags.iter().filter(|d| d.is_error()).count();
                for (idx, (i, j)) in tuples.enumerate() {
                    let before = self.nodes;
                    env.push((vars[0].name.clone(), members[i]));
                    if vars.len() == 2 {
                        env.push((vars[1].name.clone(), members[j]));
                    }
                    parts.push(self.formula(body, env));
                    env.truncate(env.len() - vars.len());
                    if self.too_large {
                        return bad;
                    }
                    // An index can make one instance wrong and not the others (`uav[i + 1]`):
                    // stop at the first that is.
                    if indices && self.diags.iter().filter(|d| d.is_error()).count() > errors_before
                    {
                        return bad;
                    }
                    if idx == 0 {
                        // Count the expansion before building it: every instance is as large
                        // as the first (the body is the same, only the agents differ).
                        let per = (self.nodes - before).max(1);
                        let rest = per.saturating_mul(count - 1);
                        if self.nodes.saturating_add(rest) > MAX_FORMULA_NODES {
                            self.grow(rest, body.span);
                            return bad;
                        }
                        // A body with errors has them in every instance (the bindings are
                        // all agents; indices were checked above): report them once, and do
                        // not expand the rest.
                        if self.diags.iter().filter(|d| d.is_error()).count() > errors_before {
                            return bad;
                        }
                        parts.reserve_exact(count - 1);
                    }
                }
                let and = *quant == ast::Quant::Forall;
                match parts.len() {
                    0 => {
                        if and {
                            FormulaKind::True
                        } else {
                            FormulaKind::False
                        }
                    }
                    1 => return parts.pop().unwrap(),
                    _ => {
                        let parts = flatten(parts, and);
                        if and {
                            FormulaKind::And(parts)
                        } else {
                            FormulaKind::Or(parts)
                        }
                    }
                }
            }
        };
        fml(kind, span)
    }

    /// A named formula or macro call, expanded.
    pub(super) fn use_let(
        &mut self,
        id: &'a Ident,
        args: &'a [ast::Arg],
        span: Span,
        env: &mut Env,
        call: bool,
    ) -> Formula {
        let bad = fml(FormulaKind::True, span);
        let li = match self.lookup(&id.name, env) {
            Some(Err(Global::Let(li))) => li,
            Some(Ok(Binding::Poison)) => return bad,
            Some(Ok(b)) => {
                self.wrong_kind(id.span, Self::binding_kind(b), "a formula", None);
                return bad;
            }
            Some(Err(g)) => {
                let help = match g {
                    Global::Agent(_) | Global::Fleet(_) => {
                        Some(format!("to say where it is, write `{} in REGION`", id.name))
                    }
                    Global::Region(_) => Some(format!(
                        "to say an agent is there, write `AGENT in {}`",
                        id.name
                    )),
                    _ => None,
                };
                self.wrong_kind(id.span, g.kind(), "a formula", help);
                return bad;
            }
            None if call && BUILTINS.iter().any(|(b, _)| *b == id.name) => {
                self.wrong_kind(
                    span,
                    "a number",
                    "a formula",
                    Some(format!(
                        "compare it to make a predicate, e.g. `{}(...) >= 0.2`",
                        id.name
                    )),
                );
                return bad;
            }
            None => {
                self.unknown(id, env, "formula");
                return bad;
            }
        };
        if self.lets[li].unusable || self.calls.iter().any(|&(l, _)| l == li) {
            return bad;
        }
        let Some(mut inner) = self.bind_args(li, span, args, env) else {
            return bad;
        };
        if self.standalone && inner.iter().all(|(_, b)| matches!(b, Binding::Poison)) {
            // The callee's body gets the same check on its own: expanding it here again would
            // make a chain of n macros cost n² (the arguments were checked by `bind_args`).
            return bad;
        }
        let body = self.lets[li].body;
        self.calls.push((li, span));
        let mut out = self.formula(body, &mut inner);
        self.calls.pop();
        // Keep the body's span: a problem found later points into the macro.
        if !call {
            out.span = body.span;
        }
        out
    }
}
