//! Terms: arithmetic, signals, calls of the built-in functions, units.

use super::*;

impl<'a> Checker<'a> {
    pub(super) fn term(&mut self, e: &'a ast::Expr, env: &Env) -> Val {
        if !self.enter(e.span) {
            return Val::Error;
        }
        let out = self.term_inner(e, env);
        self.depth -= 1;
        out
    }

    pub(super) fn term_inner(&mut self, e: &'a ast::Expr, env: &Env) -> Val {
        let span = e.span;
        let scalar = |k: TermKind| Val::Scalar(term(k, span));
        match &e.kind {
            ExprKind::Number { value, unit } => {
                let v = match unit {
                    None => *value,
                    Some(u) if self.time_context => {
                        if *u == ast::Unit::Ms {
                            value / 1000.0
                        } else {
                            *value
                        }
                    }
                    Some(_) => {
                        self.push(
                            Diagnostic::new(Code::UnitNotAllowed, span, "a duration is not allowed here")
                                .label("time unit")
                                .help("units go on interval bounds, params and `tau`/`dt`; lengths are in metres without a unit"),
                        );
                        return Val::Error;
                    }
                };
                scalar(TermKind::Const(v))
            }
            ExprKind::Name(id) => match self.lookup(&id.name, env) {
                Some(Ok(Binding::Number(v))) => scalar(TermKind::Const(v)),
                Some(Ok(Binding::Poison)) => Val::Error,
                Some(Err(Global::Param(p))) => match self.param_value(p, Some(id.span)) {
                    Some(v) => scalar(TermKind::Const(v)),
                    None => Val::Error,
                },
                Some(Ok(b)) => {
                    let help = matches!(b, Binding::Agent(_)).then(|| agent_help(&id.name));
                    self.wrong_kind(id.span, Self::binding_kind(b), "a number", help);
                    Val::Error
                }
                Some(Err(g)) => {
                    let help = matches!(g, Global::Agent(_)).then(|| agent_help(&id.name));
                    self.wrong_kind(id.span, g.kind(), "a number", help);
                    Val::Error
                }
                None => {
                    if !self.broken.contains(&id.name) {
                        self.unknown(id, env, "param");
                    }
                    Val::Error
                }
            },
            ExprKind::Index { .. } => {
                if self.agent_ref(e, env, None).is_some() {
                    self.wrong_kind(
                        span,
                        "an agent",
                        "a number",
                        Some(agent_help(span_text_hint(e))),
                    );
                }
                Val::Error
            }
            ExprKind::Field { base, field } => self.field(base, field, span, env),
            ExprKind::Vector(items) => {
                let vals: Vec<Val> = items.iter().map(|i| self.term(i, env)).collect();
                if items.len() != 3 {
                    self.push(
                        Diagnostic::new(
                            Code::VectorLength,
                            span,
                            format!("a vector has 3 components, found {}", items.len()),
                        )
                        .label("not [x, y, z]"),
                    );
                    return Val::Error;
                }
                let mut comps = Vec::with_capacity(3);
                for (v, it) in vals.into_iter().zip(items) {
                    match v {
                        Val::Scalar(t) => comps.push(t),
                        Val::Error => return Val::Error,
                        Val::Vector(_) => {
                            self.push(
                                Diagnostic::new(
                                    Code::TypeMismatch,
                                    it.span,
                                    "a vector component must be a number",
                                )
                                .label("a vector"),
                            );
                            return Val::Error;
                        }
                    }
                }
                let arr: [Term; 3] = comps.try_into().expect("three components");
                Val::Vector(Box::new(arr))
            }
            ExprKind::Neg(a) => match self.term(a, env) {
                Val::Scalar(t) => Val::Scalar(neg(t, span)),
                Val::Vector(v) => Val::Vector(Box::new(v.map(|t| neg(t, span)))),
                Val::Error => Val::Error,
            },
            ExprKind::Binary {
                op,
                op_span,
                lhs,
                rhs,
            } => {
                let l = self.term(lhs, env);
                let r = self.term(rhs, env);
                let v = self.binary(*op, *op_span, l, r, lhs.span, rhs.span, span);
                self.finite(v, span)
            }
            ExprKind::Call { name, args } => {
                let v = self.call(name, args, span, env);
                self.finite(v, span)
            }
        }
    }

    /// Rejects a folded value that is infinite or NaN (`1e308 * 10`, `a.x / 1e-320`): the
    /// constant, or a signal's coefficient, at the top of the term just built. Its operands
    /// were checked when they were built.
    pub(super) fn finite(&mut self, v: Val, span: Span) -> Val {
        let bad = |t: &Term| match t.kind {
            TermKind::Const(c) | TermKind::Scale(c, _) => (!c.is_finite()).then_some(c),
            _ => None,
        };
        let found = match &v {
            Val::Scalar(t) => bad(t),
            Val::Vector(ts) => ts.iter().find_map(bad),
            Val::Error => None,
        };
        let Some(c) = found else { return v };
        let what = if c.is_nan() {
            "is not a number (NaN)".to_string()
        } else {
            format!("overflows to {}", if c > 0.0 { "+inf" } else { "-inf" })
        };
        self.push(
            Diagnostic::new(Code::NonFinite, span, format!("this expression {what}"))
                .label("computed with f64, beyond about ±1.8e308")
                .help("use smaller numbers: every constant and coefficient must be finite"),
        );
        Val::Error
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn binary(
        &mut self,
        op: ast::BinOp,
        op_span: Span,
        l: Val,
        r: Val,
        ls: Span,
        rs: Span,
        span: Span,
    ) -> Val {
        use ast::BinOp::*;
        match (op, l, r) {
            (_, Val::Error, _) | (_, _, Val::Error) => Val::Error,
            (Add | Sub, Val::Scalar(a), Val::Scalar(b)) => Val::Scalar(add(op == Sub, a, b, span)),
            (Add | Sub, Val::Vector(a), Val::Vector(b)) => {
                let [a0, a1, a2] = *a;
                let [b0, b1, b2] = *b;
                let s = op == Sub;
                Val::Vector(Box::new([
                    add(s, a0, b0, span),
                    add(s, a1, b1, span),
                    add(s, a2, b2, span),
                ]))
            }
            (Add | Sub, l, _) => {
                let at = if matches!(l, Val::Vector(_)) { rs } else { ls };
                self.push(
                    Diagnostic::new(
                        Code::TypeMismatch,
                        op_span,
                        "cannot add a vector and a number",
                    )
                    .label("vector and number")
                    .also(at, "the number side")
                    .help("take a component (`.x`) or a norm (`norm(...)`) of the vector"),
                );
                Val::Error
            }
            (Mul, Val::Vector(_), Val::Vector(_)) => {
                self.push(
                    Diagnostic::new(Code::TypeMismatch, op_span, "cannot multiply two vectors")
                        .label("vector * vector")
                        .help("multiply a vector by a constant number, or compare components"),
                );
                Val::Error
            }
            (Mul, a, b) => {
                // One side must be a constant number.
                let (c, other) = match (&a, &b) {
                    (Val::Scalar(t), _) if konst(t).is_some() => (konst(t).unwrap(), b),
                    (_, Val::Scalar(t)) if konst(t).is_some() => (konst(t).unwrap(), a),
                    _ => {
                        self.push(
                            Diagnostic::new(Code::NonlinearTerm, op_span, "product of two signals")
                                .label("neither side is a constant")
                                .also(ls, "a signal")
                                .also(rs, "a signal")
                                .help(
                                    "terms are affine in the signals: multiply by constants only",
                                ),
                        );
                        return Val::Error;
                    }
                };
                scale(c, other, span)
            }
            (Div, a, Val::Scalar(t)) if konst(&t).is_some() => {
                let c = konst(&t).unwrap();
                if c == 0.0 {
                    self.push(
                        Diagnostic::new(Code::DivisionByZero, rs, "division by zero")
                            .label("this is 0"),
                    );
                    return Val::Error;
                }
                scale(1.0 / c, a, span)
            }
            (Div, _, Val::Vector(_)) => {
                self.push(
                    Diagnostic::new(Code::TypeMismatch, rs, "cannot divide by a vector")
                        .label("a vector"),
                );
                Val::Error
            }
            (Div, _, _) => {
                self.push(
                    Diagnostic::new(Code::NonlinearTerm, rs, "division by a signal")
                        .label("not a constant")
                        .help("terms are affine in the signals: divide by constants only"),
                );
                Val::Error
            }
        }
    }

    pub(super) fn field(
        &mut self,
        base: &'a ast::Expr,
        field: &Ident,
        span: Span,
        env: &Env,
    ) -> Val {
        let f = field.name.as_str();
        let comp = |name: &str| match name {
            "x" => Some(Axis::X),
            "y" => Some(Axis::Y),
            "z" => Some(Axis::Z),
            _ => None,
        };
        // An agent: `.pos`, `.vel`, `.acc` or a position component.
        let names_agent = match &base.kind {
            ExprKind::Name(id) => matches!(
                self.lookup(&id.name, env),
                Some(Ok(Binding::Agent(_)))
                    | Some(Err(Global::Agent(_)))
                    | Some(Err(Global::Fleet(_)))
            ),
            ExprKind::Index { .. } => true,
            _ => false,
        };
        if names_agent {
            let Some(a) = self.agent_ref(base, env, None) else {
                return Val::Error;
            };
            let sig = |s| {
                Val::Vector(Box::new(Axis::ALL.map(|axis| {
                    term(
                        TermKind::Signal {
                            agent: a,
                            signal: s,
                            axis,
                        },
                        span,
                    )
                })))
            };
            return match f {
                "pos" => sig(Signal::Pos),
                "vel" => sig(Signal::Vel),
                "acc" => sig(Signal::Acc),
                _ => match comp(f) {
                    Some(axis) => Val::Scalar(term(
                        TermKind::Signal {
                            agent: a,
                            signal: Signal::Pos,
                            axis,
                        },
                        span,
                    )),
                    None => {
                        self.bad_field(field, "agents have `.pos`, `.vel`, `.acc` and the position components `.x`, `.y`, `.z`");
                        Val::Error
                    }
                },
            };
        }
        if let ExprKind::Name(id) = &base.kind {
            if matches!(self.lookup(&id.name, env), Some(Ok(Binding::Poison))) {
                return Val::Error;
            }
        }
        match self.term(base, env) {
            Val::Error => Val::Error,
            Val::Vector(v) => match comp(f) {
                Some(axis) => {
                    let [x, y, z] = *v;
                    let mut t = [x, y, z].into_iter().nth(axis as usize).unwrap();
                    t.span = span;
                    Val::Scalar(t)
                }
                None => {
                    self.bad_field(field, "vectors have the components `.x`, `.y`, `.z`");
                    Val::Error
                }
            },
            Val::Scalar(_) => {
                self.push(
                    Diagnostic::new(
                        Code::TypeMismatch,
                        field.span,
                        format!("a number has no field `.{f}`"),
                    )
                    .label("not a vector"),
                );
                Val::Error
            }
        }
    }

    pub(super) fn bad_field(&mut self, field: &Ident, what: &str) {
        let mut d = Diagnostic::new(
            Code::UnknownField,
            field.span,
            format!("unknown field `.{}`", field.name),
        )
        .label(what.to_string());
        if let Some(s) = suggest(&field.name, SIGNAL_FIELDS.iter().copied()) {
            d = d.help(format!("did you mean `.{s}`?"));
        }
        self.push(d);
    }

    pub(super) fn call(
        &mut self,
        name: &'a Ident,
        args: &'a [ast::Arg],
        span: Span,
        env: &Env,
    ) -> Val {
        let Some(&(fname, arity)) = BUILTINS.iter().find(|(b, _)| *b == name.name) else {
            match self.lookup(&name.name, env) {
                Some(Err(Global::Let(_))) => self.wrong_kind(
                    span,
                    "a formula",
                    "a number",
                    Some(format!(
                        "`{}` is a formula macro; use it as a formula, not inside a term",
                        name.name
                    )),
                ),
                Some(Ok(Binding::Poison)) => {}
                Some(_) => self.wrong_kind(name.span, "a name", "a function", None),
                None => {
                    if !self.broken.contains(&name.name) {
                        let builtins: Vec<&str> = BUILTINS.iter().map(|(b, _)| *b).collect();
                        let mut d = Diagnostic::new(
                            Code::UnknownName,
                            name.span,
                            format!("unknown function `{}`", name.name),
                        )
                        .label("not a built-in function");
                        d = match suggest(&name.name, builtins.iter().copied()) {
                            Some(s) => d.help(format!("did you mean `{s}`?")),
                            None => d.help(format!("the functions are {}", builtins.join(", "))),
                        };
                        self.push(d);
                    }
                }
            }
            return Val::Error;
        };
        let ok_arity = match arity {
            Some(n) => args.len() == n,
            None => !args.is_empty(),
        };
        if !ok_arity {
            let takes = match arity {
                Some(1) => "1 argument".to_string(),
                Some(n) => format!("{n} arguments"),
                None => "at least 1 argument".to_string(),
            };
            self.push(
                Diagnostic::new(
                    Code::MacroArity,
                    span,
                    format!("`{fname}` takes {takes} but {} given", given(args.len())),
                )
                .label(plural(args.len(), "argument")),
            );
            return Val::Error;
        }
        let exprs: Vec<&'a ast::Expr> = args
            .iter()
            .filter_map(|a| match a {
                ast::Arg::Expr(e) => Some(e),
                ast::Arg::Region(r) => {
                    self.wrong_kind(r.span, "a region", "a term", None);
                    None
                }
            })
            .collect();
        if exprs.len() != args.len() {
            return Val::Error;
        }
        if fname == "count" {
            // The size of a fleet (after `--agents`), a constant.
            let e = exprs[0];
            let ast::ExprKind::Name(id) = &e.kind else {
                self.wrong_kind(e.span, "an expression", "a fleet name", None);
                return Val::Error;
            };
            return match self.lookup(&id.name, env) {
                Some(Err(Global::Fleet(f))) if f != usize::MAX && f < self.fleets.len() => {
                    Val::Scalar(term(TermKind::Const(self.fleets[f].size as f64), span))
                }
                Some(Err(Global::Fleet(_))) => {
                    // Params, regions and the planner block are checked before the fleets.
                    self.push(
                        Diagnostic::new(
                            Code::CountOutsideFormula,
                            span,
                            format!("`count({})` is not known here", id.name),
                        )
                        .label("fleet sizes are known only in formulas")
                        .help(
                            "use `count` in the mission and in `let` formulas; write the \
                             size itself in params, regions, fleets and the planner block",
                        ),
                    );
                    Val::Error
                }
                Some(Ok(Binding::Poison)) => Val::Error,
                Some(Ok(b)) => {
                    self.wrong_kind(id.span, Self::binding_kind(b), "a fleet", None);
                    Val::Error
                }
                Some(Err(g)) => {
                    self.wrong_kind(id.span, g.kind(), "a fleet", None);
                    Val::Error
                }
                None => {
                    self.unknown(id, env, "fleet");
                    Val::Error
                }
            };
        }
        if fname == "dist" || fname == "dist_inf" {
            let a = self.agent_ref(exprs[0], env, None);
            let b = self.agent_ref(exprs[1], env, None);
            let (Some(a), Some(b)) = (a, b) else {
                return Val::Error;
            };
            let comps = Axis::ALL.map(|axis| {
                let s = |agent| {
                    term(
                        TermKind::Signal {
                            agent,
                            signal: Signal::Pos,
                            axis,
                        },
                        span,
                    )
                };
                term(TermKind::Sub(Box::new(s(a)), Box::new(s(b))), span)
            });
            let k = if fname == "dist" {
                TermKind::Norm(Box::new(comps))
            } else {
                TermKind::NormInf(Box::new(comps))
            };
            return Val::Scalar(term(k, span));
        }
        let vals: Vec<Val> = exprs.iter().map(|e| self.term(e, env)).collect();
        if vals.iter().any(|v| matches!(v, Val::Error)) {
            return Val::Error;
        }
        match fname {
            "norm" | "norm_inf" => match vals.into_iter().next().unwrap() {
                Val::Vector(v) => {
                    if let Some(c) = v.iter().map(konst).collect::<Option<Vec<f64>>>() {
                        let n = if fname == "norm" {
                            c.iter().map(|x| x * x).sum::<f64>().sqrt()
                        } else {
                            c.iter().fold(0.0f64, |m, x| m.max(x.abs()))
                        };
                        return Val::Scalar(term(TermKind::Const(n), span));
                    }
                    let k = if fname == "norm" {
                        TermKind::Norm(v)
                    } else {
                        TermKind::NormInf(v)
                    };
                    Val::Scalar(term(k, span))
                }
                _ => {
                    self.push(
                        Diagnostic::new(
                            Code::TypeMismatch,
                            exprs[0].span,
                            format!("`{fname}` takes a vector, found a number"),
                        )
                        .label("a number")
                        .help("use `abs(...)` for the magnitude of a number"),
                    );
                    Val::Error
                }
            },
            _ => {
                let mut ts = Vec::with_capacity(vals.len());
                for (v, e) in vals.into_iter().zip(&exprs) {
                    match v {
                        Val::Scalar(t) => ts.push(t),
                        _ => {
                            let help = if fname == "abs" {
                                "use `norm(...)` for the length of a vector"
                            } else {
                                "take a component (`.x`) or a norm"
                            };
                            self.push(
                                Diagnostic::new(
                                    Code::TypeMismatch,
                                    e.span,
                                    format!("`{fname}` takes numbers, found a vector"),
                                )
                                .label("a vector")
                                .help(help),
                            );
                            return Val::Error;
                        }
                    }
                }
                let consts: Option<Vec<f64>> = ts.iter().map(konst).collect();
                if let Some(c) = consts {
                    let v = match fname {
                        "abs" => c[0].abs(),
                        "min" => c.iter().copied().fold(f64::INFINITY, f64::min),
                        _ => c.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                    };
                    return Val::Scalar(term(TermKind::Const(v), span));
                }
                let k = match fname {
                    "abs" => TermKind::Abs(Box::new(ts.pop().unwrap())),
                    "min" if ts.len() == 1 => return Val::Scalar(ts.pop().unwrap()),
                    "max" if ts.len() == 1 => return Val::Scalar(ts.pop().unwrap()),
                    "min" => TermKind::Min(ts),
                    _ => TermKind::Max(ts),
                };
                Val::Scalar(term(k, span))
            }
        }
    }
}
