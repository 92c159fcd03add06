//! The `planner { ... }` block: settings, their ranges, the workspace, the sample grid.

use super::*;

impl<'a> Checker<'a> {
    pub(super) fn planner(&mut self, fields: &'a [ast::Field]) {
        let mut seen: HashMap<&str, Span> = HashMap::new();
        let mut tau_span = None;
        let mut dt_span = None;
        for f in fields {
            let name = f.name.name.as_str();
            if !SETTINGS.contains(&name) {
                let mut d = Diagnostic::new(
                    Code::UnknownSetting,
                    f.name.span,
                    format!("unknown planner setting `{name}`"),
                )
                .label("not a setting");
                d = match suggest(name, SETTINGS.iter().copied()) {
                    Some(s) => d.help(format!("did you mean `{s}`?")),
                    None => d.help(format!("the settings are {}", SETTINGS.join(", "))),
                };
                self.push(d);
                continue;
            }
            if let Some(first) = seen.insert(name, f.name.span) {
                self.duplicate_field(&f.name, first);
                continue;
            }
            let value = match &f.kind {
                FieldKind::Assign(v) => v,
                FieldKind::In { .. } => {
                    self.push(
                        Diagnostic::new(
                            Code::Syntax,
                            f.span,
                            format!("`{name}` takes `=`, not `in`"),
                        )
                        .label("write `NAME = VALUE;`"),
                    );
                    continue;
                }
            };
            let expr = match value {
                ast::Value::Expr(e) => Some(e),
                ast::Value::Region(_) => None,
            };
            match (name, value, expr) {
                ("workspace", ast::Value::Region(r), _) => {
                    if r.shape != ast::ShapeKind::Box {
                        self.wrong_kind(
                            r.span,
                            "a ball",
                            "a box",
                            Some("the workspace is `box(lo, hi)`".into()),
                        );
                    } else if let Some(Shape::Box { lo, hi }) = self.shape(r, &Vec::new()) {
                        self.planner.workspace = Some((lo, hi));
                    }
                }
                ("workspace", _, Some(e)) => self.workspace_name(e),
                (_, ast::Value::Region(r), _) => {
                    self.wrong_kind(r.span, "a region", "a number", None);
                }
                ("tau" | "dt", _, Some(e)) => {
                    if let Some(v) = self.time(e, &Vec::new()) {
                        if v <= 0.0 {
                            self.push(
                                Diagnostic::new(
                                    Code::NonPositiveStep,
                                    e.span,
                                    format!("`{name}` must be positive, found {v}"),
                                )
                                .label("not positive")
                                .help(if name == "tau" {
                                    "the default is `tau = 1s;`"
                                } else {
                                    "the default is `dt = 50ms;`"
                                }),
                            );
                            self.planner_ok = false;
                        } else if name == "tau" {
                            self.planner.tau = v;
                            tau_span = Some(e.span);
                        } else {
                            self.planner.dt = v;
                            dt_span = Some(e.span);
                        }
                    } else {
                        self.planner_ok = false;
                    }
                }
                ("vel" | "acc", _, Some(e)) => {
                    if let Some(b) = self.bounds(e, name) {
                        if name == "vel" {
                            self.planner.vel = b;
                        } else {
                            self.planner.acc = b;
                        }
                    }
                }
                ("k" | "start_separation", _, Some(e)) => {
                    if let Some(v) = self.constant(e, &Vec::new()) {
                        let ok = if name == "k" { v > 0.0 } else { v >= 0.0 };
                        if !ok {
                            let need = if name == "k" {
                                "positive"
                            } else {
                                "zero or more"
                            };
                            self.push(
                                Diagnostic::new(
                                    Code::BadValue,
                                    e.span,
                                    format!("`{name}` must be {need}, found {v}"),
                                )
                                .label("out of range"),
                            );
                        } else if name == "k" {
                            self.planner.k = Some(v);
                        } else {
                            self.planner.start_separation = v;
                        }
                    }
                }
                ("seed", _, Some(e)) => {
                    if let Some(v) = self.constant(e, &Vec::new()) {
                        if v >= 0.0 && is_int(v) && v < 2f64.powi(53) {
                            self.planner.seed = Some(v.round() as u64);
                        } else {
                            self.push(
                                Diagnostic::new(
                                    Code::BadValue,
                                    e.span,
                                    format!("`seed` must be a whole number >= 0, found {v}"),
                                )
                                .label("out of range"),
                            );
                        }
                    }
                }
                _ => {}
            }
        }
        let (tau, dt) = (self.planner.tau, self.planner.dt);
        if self.planner_ok && !is_int(tau / dt) {
            let span = tau_span.or(dt_span).unwrap_or_default();
            let mut d = Diagnostic::new(
                Code::TauNotMultiple,
                span,
                format!("`tau` ({tau} s) is not a whole multiple of `dt` ({dt} s)"),
            )
            .label("tau / dt must be a whole number")
            .help("each spline segment is sampled every dt, so tau = n * dt for a whole n");
            if let (Some(t), Some(d2)) = (tau_span, dt_span) {
                if t != span {
                    d = d.also(t, "tau");
                }
                d = d.also(d2, "dt");
            }
            self.push(d);
            self.planner_ok = false;
        }
    }

    /// `workspace = NAME;` naming a box region.
    pub(super) fn workspace_name(&mut self, e: &'a ast::Expr) {
        let help =
            || Some("the workspace is `box(lo, hi)` or the name of a box region".to_string());
        let ExprKind::Name(id) = &e.kind else {
            return self.wrong_kind(e.span, "a term", "a box", help());
        };
        match self.lookup(&id.name, &Vec::new()) {
            Some(Err(Global::Region(r))) if self.bad_regions.contains(&r) => {}
            Some(Err(Global::Region(r))) => match self.regions[r].shape {
                Shape::Box { lo, hi } => self.planner.workspace = Some((lo, hi)),
                Shape::Ball { .. } => self.wrong_kind(e.span, "a ball", "a box", help()),
            },
            Some(Err(g)) => self.wrong_kind(e.span, g.kind(), "a box", help()),
            _ => self.unknown(id, &Vec::new(), "region"),
        }
    }

    pub(super) fn duplicate_field(&mut self, name: &Ident, first: Span) {
        self.push(
            Diagnostic::new(
                Code::DuplicateField,
                name.span,
                format!("`{}` is given twice", name.name),
            )
            .label("given again")
            .also(first, "first given here")
            .help("keep one"),
        );
    }
}
