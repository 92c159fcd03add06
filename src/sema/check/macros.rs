//! `let` macros: parameter kinds (inferred by walking each body), expansion, recursion.

use super::*;

impl<'a> Checker<'a> {
    pub(super) fn macros(&mut self) {
        // Recursion: depth-first search over references between lets.
        let n = self.lets.len();
        let mut state = vec![0u8; n]; // 0 new, 1 on stack, 2 done
        for i in 0..n {
            if state[i] == 0 {
                self.let_cycles(i, &mut state, &mut Vec::new());
            }
        }
        // Infer parameter kinds callees first, so that a parameter passed on to another macro
        // takes the kind that macro gives it.
        let mut seen = vec![false; n];
        let mut order = Vec::with_capacity(n);
        for i in 0..n {
            self.callees_first(i, &mut seen, &mut order);
        }
        for i in order {
            self.infer_kinds(i);
        }
        // Check every body once on its own, with parameters unknown: reports problems in macros
        // that are never called, and those that do not depend on the arguments.
        for i in 0..n {
            if self.lets[i].unusable {
                continue;
            }
            let mut env: Env = Vec::new();
            for p in &self.lets[i].params {
                env.push((p.name.clone(), Binding::Poison));
            }
            let body = self.lets[i].body;
            let saved = self.nodes;
            self.standalone = true;
            let _ = self.formula(body, &mut env);
            self.standalone = false;
            self.nodes = saved;
            for (j, p) in self.lets[i].params.clone().iter().enumerate() {
                if self.lets[i].params[..j].iter().any(|q| q.name == p.name) {
                    let first = self.lets[i]
                        .params
                        .iter()
                        .find(|q| q.name == p.name)
                        .unwrap()
                        .span;
                    self.push(
                        Diagnostic::new(
                            Code::DuplicateDefinition,
                            p.span,
                            format!("parameter `{}` is listed twice", p.name),
                        )
                        .label("again")
                        .also(first, "first here"),
                    );
                } else if self.globals.contains_key(p.name.as_str()) {
                    self.shadow_warning(p);
                }
            }
        }
    }

    pub(super) fn shadow_warning(&mut self, id: &Ident) {
        let (g, global) = self.globals[id.name.as_str()];
        self.push(
            Diagnostic::new(
                Code::ShadowedName,
                id.span,
                format!("`{}` hides {} of the same name", id.name, g.kind()),
            )
            .label("inside, the name means this")
            .also(global, "hidden")
            .help("rename it to keep both visible"),
        );
    }

    pub(super) fn callees_first(&self, i: usize, seen: &mut Vec<bool>, order: &mut Vec<usize>) {
        if std::mem::replace(&mut seen[i], true) {
            return;
        }
        let params: Vec<&str> = self.lets[i]
            .params
            .iter()
            .map(|p| p.name.as_str())
            .collect();
        let mut refs = Vec::new();
        collect_refs(self.lets[i].body, &params, &mut refs);
        for (name, _) in refs {
            if let Some((Global::Let(j), _)) = self.globals.get(name.as_str()) {
                self.callees_first(*j, seen, order);
            }
        }
        order.push(i);
    }

    pub(super) fn let_cycles(
        &mut self,
        i: usize,
        state: &mut Vec<u8>,
        stack: &mut Vec<(usize, Span)>,
    ) {
        state[i] = 1;
        let mut refs = Vec::new();
        let params: Vec<&str> = self.lets[i]
            .params
            .iter()
            .map(|p| p.name.as_str())
            .collect();
        collect_refs(self.lets[i].body, &params, &mut refs);
        for (name, span) in refs {
            let Some((Global::Let(j), _)) = self.globals.get(name.as_str()).copied() else {
                continue;
            };
            match state[j] {
                1 => {
                    // A cycle from j through the stack back to j.
                    let from = stack
                        .iter()
                        .position(|&(k, _)| k == j)
                        .map_or(stack.len(), |p| p);
                    let mut members: Vec<usize> = stack[from..].iter().map(|&(k, _)| k).collect();
                    members.push(i);
                    let path: Vec<String> = members
                        .iter()
                        .chain([&j])
                        .map(|&k| format!("`{}`", self.lets[k].name.name))
                        .collect();
                    let def = self.lets[j].name.span;
                    self.push(
                        Diagnostic::new(
                            Code::RecursiveMacro,
                            span,
                            format!("`{}` refers to itself", self.lets[j].name.name),
                        )
                        .label("recursive use")
                        .also(def, "defined here")
                        .help("formulas are expanded when checked, so they cannot be recursive")
                        .note(format!("cycle: {}", path.join(" -> "))),
                    );
                    for k in members {
                        self.lets[k].unusable = true;
                    }
                    self.lets[j].unusable = true;
                }
                0 => {
                    stack.push((i, span));
                    self.let_cycles(j, state, stack);
                    stack.pop();
                }
                _ => {}
            }
        }
        state[i] = 2;
    }

    /// Infers the kind of each parameter of let `i` from how its body uses it.
    pub(super) fn infer_kinds(&mut self, i: usize) {
        let params: Vec<String> = self.lets[i].params.iter().map(|p| p.name.clone()).collect();
        if params.is_empty() {
            return;
        }
        let mut uses: Vec<(usize, Use, Span)> = Vec::new();
        let mut shadowed = Vec::new();
        let mut walker = UseWalker {
            params: &params,
            shadowed: &mut shadowed,
            uses: &mut uses,
            lets: &self.lets,
            globals: &self.globals,
        };
        walker.formula(self.lets[i].body);
        for (p, u, span) in uses {
            let kind = match u {
                Use::Kind(k) => k,
                Use::Formula | Use::Set => {
                    let what = if u == Use::Formula {
                        "a formula"
                    } else {
                        "a set"
                    };
                    self.push(
                        Diagnostic::new(
                            Code::MacroParamKind,
                            span,
                            format!("parameter `{}` is used as {what}", params[p]),
                        )
                        .label(format!("{what} is needed here"))
                        .help("macro arguments are agents, regions or numbers"),
                    );
                    self.lets[i].unusable = true;
                    continue;
                }
            };
            match self.lets[i].kinds[p] {
                None => self.lets[i].kinds[p] = Some((kind, span)),
                Some((k, first)) if k != kind => {
                    self.push(
                        Diagnostic::new(
                            Code::MacroParamKind,
                            span,
                            format!("parameter `{}` is used as {} and as {}", params[p], k.article(), kind.article()),
                        )
                        .label(format!("used as {} here", kind.article()))
                        .also(first, format!("used as {} here", k.article()))
                        .help("a parameter stands for one kind of thing: an agent, a region or a number"),
                    );
                    self.lets[i].unusable = true;
                }
                _ => {}
            }
        }
    }

    /// Binds the arguments of a call to let `li`; `None` when they do not fit.
    pub(super) fn bind_args(
        &mut self,
        li: usize,
        call: Span,
        args: &'a [ast::Arg],
        env: &Env,
    ) -> Option<Env> {
        let (name, params) = (self.lets[li].name, self.lets[li].params.clone());
        if args.len() != params.len() {
            let takes = match params.len() {
                0 => "no arguments".to_string(),
                1 => "1 argument".to_string(),
                n => format!("{n} arguments"),
            };
            let sig: Vec<&str> = params.iter().map(|p| p.name.as_str()).collect();
            self.push(
                Diagnostic::new(
                    Code::MacroArity,
                    call,
                    format!(
                        "`{}` takes {takes} but {} given",
                        name.name,
                        given(args.len())
                    ),
                )
                .label(plural(args.len(), "argument"))
                .also(
                    name.span,
                    format!("defined as `{}({})`", name.name, sig.join(", ")),
                )
                .help(if params.is_empty() {
                    format!("write `{}` without arguments", name.name)
                } else {
                    format!("call it as `{}({})`", name.name, sig.join(", "))
                }),
            );
            return None;
        }
        let mut out: Env = Vec::new();
        for (j, (p, a)) in params.iter().zip(args).enumerate() {
            let kind = self.lets[li].kinds[j];
            let b = match (kind, a) {
                (None, _) => Some(Binding::Poison), // unused parameter
                (Some((ParamKind::Region, _)), ast::Arg::Region(r)) => {
                    self.inline_region(r, env).map(Binding::Region)
                }
                (
                    Some((ParamKind::Region, _)),
                    ast::Arg::Expr(ast::Expr {
                        kind: ExprKind::Name(id),
                        ..
                    }),
                ) => self.region_arg(id, env, p, kind.unwrap().1),
                (Some((ParamKind::Agent, first)), ast::Arg::Expr(e)) => {
                    self.agent_ref(e, env, Some((p, first))).map(Binding::Agent)
                }
                (Some((ParamKind::Number, _)), ast::Arg::Expr(e)) => {
                    self.time(e, env).map(Binding::Number)
                }
                (Some((k, first)), a) => {
                    let found = if matches!(a, ast::Arg::Region(_)) {
                        "a region"
                    } else {
                        "a term"
                    };
                    self.arg_kind_error(a.span(), found, k, p, first);
                    None
                }
            };
            match b {
                Some(b) => out.push((p.name.clone(), b)),
                None => out.push((p.name.clone(), Binding::Poison)),
            }
        }
        Some(out)
    }

    pub(super) fn arg_kind_error(
        &mut self,
        at: Span,
        found: &str,
        k: ParamKind,
        p: &Ident,
        first: Span,
    ) {
        self.push(
            Diagnostic::new(
                Code::WrongKind,
                at,
                format!("expected {}, found {found}", k.article()),
            )
            .label(format!("`{}` must be {}", p.name, k.article()))
            .also(
                first,
                format!("`{}` is used as {} here", p.name, k.article()),
            ),
        );
    }

    pub(super) fn region_arg(
        &mut self,
        id: &Ident,
        env: &Env,
        p: &Ident,
        first: Span,
    ) -> Option<Binding> {
        match self.lookup(&id.name, env) {
            Some(Ok(Binding::Region(r))) | Some(Err(Global::Region(r))) => Some(Binding::Region(r)),
            Some(Ok(Binding::Poison)) => None,
            Some(Ok(b)) => {
                self.arg_kind_error(id.span, Self::binding_kind(b), ParamKind::Region, p, first);
                None
            }
            Some(Err(g)) => {
                self.arg_kind_error(id.span, g.kind(), ParamKind::Region, p, first);
                None
            }
            None => {
                self.unknown(id, env, "region");
                None
            }
        }
    }
}

/// Names of lets referred to in a formula (not hidden by `params`), with where.
pub(super) fn collect_refs(f: &ast::Formula, params: &[&str], out: &mut Vec<(String, Span)>) {
    use AF::*;
    match &f.kind {
        Ref(id) | Call { name: id, .. } => {
            if !params.contains(&id.name.as_str()) {
                out.push((id.name.clone(), id.span));
            }
        }
        True | False | Pred { .. } | In { .. } => {}
        Not(a) | Always { body: a, .. } | Eventually { body: a, .. } | Quant { body: a, .. } => {
            collect_refs(a, params, out)
        }
        And(xs) | Or(xs) => xs.iter().for_each(|x| collect_refs(x, params, out)),
        Implies(a, b) | Iff(a, b) | Until { lhs: a, rhs: b, .. } => {
            collect_refs(a, params, out);
            collect_refs(b, params, out);
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Use {
    Kind(ParamKind),
    Formula,
    Set,
}

/// Walks a macro body recording how each parameter is used.
pub(super) struct UseWalker<'w, 'a> {
    params: &'w [String],
    shadowed: &'w mut Vec<String>,
    uses: &'w mut Vec<(usize, Use, Span)>,
    lets: &'w [LetInfo<'a>],
    globals: &'w HashMap<&'a str, (Global, Span)>,
}

impl UseWalker<'_, '_> {
    fn param(&self, name: &str) -> Option<usize> {
        if self.shadowed.iter().any(|s| s == name) {
            return None;
        }
        self.params.iter().position(|p| p == name)
    }

    fn record(&mut self, id: &Ident, u: Use) {
        if let Some(p) = self.param(&id.name) {
            self.uses.push((p, u, id.span));
        }
    }

    fn formula(&mut self, f: &ast::Formula) {
        match &f.kind {
            AF::True | AF::False => {}
            AF::Ref(id) => self.record(id, Use::Formula),
            AF::Call { name, args } => {
                self.record(name, Use::Formula);
                let callee = match self.globals.get(name.name.as_str()) {
                    Some((Global::Let(l), _)) => Some(*l),
                    _ => None,
                };
                for (j, a) in args.iter().enumerate() {
                    match a {
                        ast::Arg::Region(r) => self.region_expr(r),
                        ast::Arg::Expr(e) => {
                            let kind = callee.and_then(|l| {
                                self.lets[l].kinds.get(j).copied().flatten().map(|(k, _)| k)
                            });
                            match (&e.kind, kind) {
                                (ExprKind::Name(id), Some(k)) => self.record(id, Use::Kind(k)),
                                (_, Some(ParamKind::Agent)) => self.agent(e),
                                _ => self.expr(e),
                            }
                        }
                    }
                }
            }
            AF::Pred { lhs, rhs, .. } => {
                self.expr(lhs);
                self.expr(rhs);
            }
            AF::In { agent, region } => {
                self.agent(agent);
                match region {
                    ast::RegionRef::Name(id) => self.record(id, Use::Kind(ParamKind::Region)),
                    ast::RegionRef::Inline(r) => self.region_expr(r),
                    ast::RegionRef::Indexed { index, .. } => self.expr(index),
                }
            }
            AF::Not(a) => self.formula(a),
            AF::And(xs) | AF::Or(xs) => xs.iter().for_each(|x| self.formula(x)),
            AF::Implies(a, b) | AF::Iff(a, b) => {
                self.formula(a);
                self.formula(b);
            }
            AF::Always { interval, body, .. } | AF::Eventually { interval, body, .. } => {
                self.interval(interval);
                self.formula(body);
            }
            AF::Until {
                interval, lhs, rhs, ..
            } => {
                self.interval(interval);
                self.formula(lhs);
                self.formula(rhs);
            }
            AF::Quant {
                binder, set, body, ..
            } => {
                match set {
                    ast::SetExpr::Fleet(id) => self.record(id, Use::Set),
                    ast::SetExpr::Literal(items, _) => items.iter().for_each(|e| self.agent(e)),
                    ast::SetExpr::All(_) => {}
                    ast::SetExpr::Range(lo, hi, _) => {
                        self.expr(lo);
                        self.expr(hi);
                    }
                }
                let names: Vec<String> = match binder {
                    ast::Binder::One(x) => vec![x.name.clone()],
                    ast::Binder::Pair(x, y) => vec![x.name.clone(), y.name.clone()],
                };
                let n = names.len();
                self.shadowed.extend(names);
                self.formula(body);
                let len = self.shadowed.len();
                self.shadowed.truncate(len - n);
            }
        }
    }

    fn interval(&mut self, iv: &Option<ast::Interval>) {
        if let Some(iv) = iv {
            self.expr(&iv.lo);
            self.expr(&iv.hi);
        }
    }

    fn region_expr(&mut self, r: &ast::RegionExpr) {
        self.expr(&r.a);
        self.expr(&r.b);
    }

    fn agent(&mut self, e: &ast::Expr) {
        match &e.kind {
            ExprKind::Name(id) => self.record(id, Use::Kind(ParamKind::Agent)),
            _ => self.expr(e),
        }
    }

    fn expr(&mut self, e: &ast::Expr) {
        match &e.kind {
            ExprKind::Number { .. } => {}
            ExprKind::Name(id) => self.record(id, Use::Kind(ParamKind::Number)),
            ExprKind::Index { index, .. } => self.expr(index),
            ExprKind::Call { name, args } => {
                let agents = name.name == "dist" || name.name == "dist_inf";
                for a in args {
                    match a {
                        ast::Arg::Expr(x) if agents => self.agent(x),
                        ast::Arg::Expr(x) => self.expr(x),
                        ast::Arg::Region(r) => self.region_expr(r),
                    }
                }
            }
            ExprKind::Vector(xs) => xs.iter().for_each(|x| self.expr(x)),
            ExprKind::Neg(a) => self.expr(a),
            ExprKind::Binary { lhs, rhs, .. } => {
                self.expr(lhs);
                self.expr(rhs);
            }
            ExprKind::Field { base, .. } => self.agent(base),
        }
    }
}
