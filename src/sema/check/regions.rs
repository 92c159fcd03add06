//! `region` items and inline shapes.

use super::*;

impl<'a> Checker<'a> {
    pub(super) fn shape(&mut self, r: &'a ast::RegionExpr, env: &Env) -> Option<Shape> {
        let a = self.vec3(&r.a, env);
        match r.shape {
            ast::ShapeKind::Box => {
                let b = self.vec3(&r.b, env);
                let (lo, hi) = (a?, b?);
                let mut ok = true;
                for l in Axis::ALL {
                    let i = l as usize;
                    if lo[i] > hi[i] {
                        self.push(
                            Diagnostic::new(
                                Code::EmptyBox,
                                r.span,
                                format!("empty box: on the {} axis the lower corner {} exceeds the upper corner {}", l.name(), lo[i], hi[i]),
                            )
                            .label("this box contains no point")
                            .help("box(lo, hi) takes the lower corner first"),
                        );
                        ok = false;
                    } else if lo[i] == hi[i] {
                        self.push(
                            Diagnostic::new(Code::DegenerateBox, r.span, format!("box is flat on the {} axis", l.name()))
                                .label("lower and upper corner are equal here")
                                .note("membership robustness is at most 0 in a flat box, so `in` can never be satisfied robustly"),
                        );
                    }
                }
                ok.then_some(Shape::Box { lo, hi })
            }
            ast::ShapeKind::Ball => {
                let radius = self.constant(&r.b, env);
                let (center, radius) = (a?, radius?);
                if radius <= 0.0 {
                    self.push(
                        Diagnostic::new(
                            Code::BallRadius,
                            r.b.span,
                            format!("ball radius must be positive, found {radius}"),
                        )
                        .label("radius")
                        .help("ball(centre, radius) takes the radius second"),
                    );
                    return None;
                }
                Some(Shape::Ball { center, radius })
            }
        }
    }

    /// An inline `box(..)`/`ball(..)`: added to the mission's regions (once per distinct shape).
    pub(super) fn inline_region(&mut self, e: &'a ast::RegionExpr, env: &Env) -> Option<RegionId> {
        let shape = self.shape(e, env)?;
        if let Some(i) = self
            .regions
            .iter()
            .position(|x| x.name.is_none() && x.shape == shape)
        {
            return Some(RegionId(i));
        }
        self.regions.push(Region {
            name: None,
            shape,
            span: e.span,
        });
        Some(RegionId(self.regions.len() - 1))
    }

    pub(super) fn region(&mut self, r: &'a ast::RegionRef, env: &Env) -> Option<RegionId> {
        match r {
            ast::RegionRef::Inline(e) => self.inline_region(e, env),
            ast::RegionRef::Name(id) => match self.lookup(&id.name, env) {
                Some(Ok(Binding::Region(r))) => Some(r),
                Some(Ok(Binding::Poison)) => None,
                Some(Ok(b)) => {
                    self.wrong_kind(id.span, Self::binding_kind(b), "a region", None);
                    None
                }
                Some(Err(Global::Region(r))) if self.bad_regions.contains(&r) => None,
                Some(Err(Global::Region(r))) => Some(r),
                Some(Err(g)) => {
                    self.wrong_kind(id.span, g.kind(), "a region", None);
                    None
                }
                None => {
                    self.unknown(id, env, "region");
                    None
                }
            },
            ast::RegionRef::Indexed { name, span, .. } => {
                let found = match self.lookup(&name.name, env) {
                    Some(Ok(Binding::Poison)) => return None,
                    Some(Err(Global::Fleet(_))) => "an agent",
                    Some(Err(g)) => g.kind(),
                    Some(Ok(b)) => Self::binding_kind(b),
                    None => {
                        self.unknown(name, env, "fleet");
                        return None;
                    }
                };
                let help = "`in` needs a region on its right, and regions are not indexed; to \
                            keep two agents close, compare their distance: `dist(a, b) <= 0.5`";
                self.wrong_kind(*span, found, "a region", Some(help.into()));
                None
            }
        }
    }
}
