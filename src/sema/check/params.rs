//! `param` items: values, units, cycles, and constant folding of terms.

use super::*;

impl<'a> Checker<'a> {
    pub(super) fn param_value(&mut self, i: usize, used_at: Option<Span>) -> Option<f64> {
        match self.params[i].state {
            ParamState::Done(v) => v,
            ParamState::Busy => {
                let name = self.params[i].name;
                let mut d = Diagnostic::new(
                    Code::RecursiveParam,
                    name.span,
                    format!("param `{}` depends on itself", name.name),
                )
                .label("this param");
                if let Some(u) = used_at {
                    d = d.also(u, "used in its own definition here");
                }
                self.push(d.help("give it a value that does not refer back to it"));
                self.params[i].state = ParamState::Done(None);
                None
            }
            ParamState::Todo => {
                self.params[i].state = ParamState::Busy;
                let expr = self.params[i].value;
                let saved = std::mem::replace(&mut self.time_context, true);
                let v = self.constant(expr, &Vec::new());
                self.time_context = saved;
                if let ParamState::Busy = self.params[i].state {
                    self.params[i].state = ParamState::Done(v);
                }
                match self.params[i].state {
                    ParamState::Done(v) => v,
                    _ => None,
                }
            }
        }
    }

    /// A constant number (params folded). Reports an error for anything else.
    pub(super) fn constant(&mut self, e: &'a ast::Expr, env: &Env) -> Option<f64> {
        match self.term(e, env) {
            Val::Scalar(t) => match konst(&t) {
                Some(c) => Some(c),
                None => {
                    self.wrong_kind(e.span, "a signal", "a constant number", None);
                    None
                }
            },
            Val::Vector(_) => {
                self.push(
                    Diagnostic::new(
                        Code::TypeMismatch,
                        e.span,
                        "expected a number, found a vector",
                    )
                    .label("a vector"),
                );
                None
            }
            Val::Error => None,
        }
    }

    /// A time (units allowed, bare numbers are seconds).
    pub(super) fn time(&mut self, e: &'a ast::Expr, env: &Env) -> Option<f64> {
        let saved = std::mem::replace(&mut self.time_context, true);
        let v = self.constant(e, env);
        self.time_context = saved;
        v
    }

    pub(super) fn vec3(&mut self, e: &'a ast::Expr, env: &Env) -> Option<Vector3<f64>> {
        match self.term(e, env) {
            Val::Vector(v) => {
                let c: Vec<f64> = v.iter().filter_map(konst).collect();
                if c.len() == 3 {
                    Some(Vector3::new(c[0], c[1], c[2]))
                } else {
                    self.wrong_kind(e.span, "a signal", "a constant vector", None);
                    None
                }
            }
            Val::Scalar(_) => {
                self.push(
                    Diagnostic::new(
                        Code::TypeMismatch,
                        e.span,
                        "expected a vector `[x, y, z]`, found a number",
                    )
                    .label("a number"),
                );
                None
            }
            Val::Error => None,
        }
    }

    /// `[lo, hi]` bounds containing 0.
    pub(super) fn bounds(&mut self, e: &'a ast::Expr, what: &str) -> Option<Bounds> {
        let ExprKind::Vector(items) = &e.kind else {
            self.push(
                Diagnostic::new(
                    Code::TypeMismatch,
                    e.span,
                    format!("`{what}` takes `[lo, hi]`"),
                )
                .label("not a pair of numbers")
                .help(format!(
                    "for example `{what} = [-1, 1];` (the same bounds on each axis)"
                )),
            );
            return None;
        };
        if items.len() != 2 {
            self.push(
                Diagnostic::new(
                    Code::VectorLength,
                    e.span,
                    format!("`{what}` takes `[lo, hi]`"),
                )
                .label(format!("{} values", items.len()))
                .help("give a lower and an upper bound, applied to each axis"),
            );
            return None;
        }
        let lo = self.constant(&items[0], &Vec::new());
        let hi = self.constant(&items[1], &Vec::new());
        let (lo, hi) = (lo?, hi?);
        if !(lo <= 0.0 && 0.0 <= hi && lo < hi) {
            self.push(
                Diagnostic::new(
                    Code::BadBounds,
                    e.span,
                    format!("`{what}` bounds [{lo}, {hi}] must satisfy lo <= 0 <= hi and lo < hi"),
                )
                .label("invalid bounds")
                .help("hovering (zero velocity and acceleration) must stay feasible"),
            );
            return None;
        }
        Some(Bounds { lo, hi })
    }
}
