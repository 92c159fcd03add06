//! `agent` and `fleet` items: starts, limits, fleet sizes, member names.

use super::*;

impl<'a> Checker<'a> {
    pub(super) fn vehicles(&mut self, file: &'a ast::File) {
        let fleets = file
            .items
            .iter()
            .filter(|i| matches!(i.kind, ast::ItemKind::Fleet { .. }))
            .count();
        if let Some(n) = self.opts.agents {
            if fleets == 0 {
                self.push(
                    Diagnostic::unplaced(Code::AgentsWithoutFleet, format!("`--agents {n}` needs a fleet, and this file has none"))
                        .help("the file names its agents one by one; drop `--agents`, or declare `fleet NAME[n] { ... }`"),
                );
            } else if fleets > 1 {
                self.push(
                    Diagnostic::unplaced(
                        Code::AgentsAmbiguous,
                        format!("`--agents {n}` is ambiguous: the file has {fleets} fleets"),
                    )
                    .help("set each fleet's size in the file instead"),
                );
            }
        }
        let override_size = if fleets == 1 { self.opts.agents } else { None };
        for item in &file.items {
            match &item.kind {
                ast::ItemKind::Agent { name, fields } => {
                    let id = self.agents.len();
                    if let Some(a) = self.agent_fields(name, fields, item.span, None, 1) {
                        let [start] = <[Start; 1]>::try_from(a.0).expect("one start for one agent");
                        self.agents.push(Agent {
                            name: name.name.clone(),
                            fleet: None,
                            start,
                            vel: a.1,
                            acc: a.2,
                            span: item.span,
                        });
                    } else {
                        // Keep the agent so names resolve; the mission is rejected anyway.
                        self.agents.push(Agent {
                            name: name.name.clone(),
                            fleet: None,
                            start: Start::Fixed(Vector3::zeros()),
                            vel: self.planner.vel,
                            acc: self.planner.acc,
                            span: item.span,
                        });
                    }
                    if self
                        .globals
                        .get(name.name.as_str())
                        .is_some_and(|(_, s)| *s == name.span)
                    {
                        self.set_global(&name.name, Global::Agent(AgentId(id)));
                    }
                }
                ast::ItemKind::Fleet {
                    name,
                    size,
                    index,
                    fields,
                } => {
                    if ["G", "F", "U"].contains(&name.name.as_str()) {
                        self.push(
                            Diagnostic::new(
                                Code::ReservedFleetName,
                                name.span,
                                format!("a fleet may not be named `{}`", name.name),
                            )
                            .label("reserved for the operator letter forms")
                            .help(format!(
                                "`{}[a, b]` is read as a temporal operator; pick another name",
                                name.name
                            )),
                        );
                    }
                    let written = self.constant(size, &Vec::new());
                    let n = match (override_size, written) {
                        (Some(n), _) => Some(n),
                        (None, Some(v)) if v >= 1.0 && is_int(v) && v <= MAX_FLEET as f64 => {
                            Some(v.round() as usize)
                        }
                        (None, Some(v)) => {
                            let why = if v > MAX_FLEET as f64 && is_int(v) {
                                format!("at most {MAX_FLEET} members are supported")
                            } else {
                                "a fleet has a whole, positive number of members".to_string()
                            };
                            self.push(
                                Diagnostic::new(
                                    Code::FleetSize,
                                    size.span,
                                    format!(
                                        "fleet size must be a positive whole number, found {v}"
                                    ),
                                )
                                .label("invalid size")
                                .help(why),
                            );
                            None
                        }
                        (None, None) => None,
                    };
                    if override_size.is_some_and(|n| n > MAX_FLEET) {
                        self.push(Diagnostic::unplaced(
                            Code::FleetSize,
                            format!("`--agents` must be at most {MAX_FLEET}"),
                        ));
                    }
                    let n = n.unwrap_or(1).min(MAX_FLEET);
                    let fid = self.fleets.len();
                    let first = self.agents.len();
                    let parts = self.agent_fields(
                        name,
                        fields,
                        item.span,
                        Some((size.span, index.as_ref())),
                        n,
                    );
                    for i in 0..n {
                        let (start, vel, acc) = match &parts {
                            Some((starts, v, a)) => (starts[i].clone(), *v, *a),
                            None => (
                                Start::Fixed(Vector3::zeros()),
                                self.planner.vel,
                                self.planner.acc,
                            ),
                        };
                        self.agents.push(Agent {
                            name: format!("{}[{}]", name.name, i + 1),
                            fleet: Some(fid),
                            start,
                            vel,
                            acc,
                            span: item.span,
                        });
                    }
                    self.fleets.push(Fleet {
                        name: name.name.clone(),
                        size: n,
                        first,
                        span: item.span,
                    });
                    if self
                        .globals
                        .get(name.name.as_str())
                        .is_some_and(|(_, s)| *s == name.span)
                    {
                        self.set_global(&name.name, Global::Fleet(fid));
                    }
                }
                _ => {}
            }
        }
    }

    /// The fields of an agent (n = 1) or of a fleet of n (with the span of its size and the
    /// name of its members' number, if it has one): one start per member, vel, acc.
    #[allow(clippy::type_complexity)]
    pub(super) fn agent_fields(
        &mut self,
        name: &Ident,
        fields: &'a [ast::Field],
        item: Span,
        fleet: Option<(Span, Option<&'a Ident>)>,
        n: usize,
    ) -> Option<(Vec<Start>, Bounds, Bounds)> {
        let fleet_size = fleet.map(|f| f.0);
        let index = fleet.and_then(|f| f.1);
        // The environment of member k's fields: its number bound to the index name.
        let member = |k: usize| -> Env {
            index.map_or_else(Vec::new, |i| {
                vec![(i.name.clone(), Binding::Number(k as f64))]
            })
        };
        let mut seen: HashMap<&str, Span> = HashMap::new();
        let (mut vel, mut acc) = (self.planner.vel, self.planner.acc);
        let mut starts: Option<Vec<Start>> = None;
        let mut ok = true;
        for f in fields {
            let fname = f.name.name.as_str();
            if !AGENT_FIELDS.contains(&fname) {
                let mut d = Diagnostic::new(
                    Code::UnknownField,
                    f.name.span,
                    format!("unknown field `{fname}`"),
                )
                .label("agents have `start`, `vel` and `acc`");
                if let Some(s) = suggest(fname, AGENT_FIELDS.iter().copied()) {
                    d = d.help(format!("did you mean `{s}`?"));
                }
                self.push(d);
                ok = false;
                continue;
            }
            if let Some(first) = seen.insert(fname, f.name.span) {
                self.duplicate_field(&f.name, first);
                ok = false;
                continue;
            }
            match (fname, &f.kind) {
                ("start", FieldKind::In { region, except }) if index.is_some() => {
                    // One region per member, from its number.
                    let mut per = Vec::with_capacity(n);
                    for k in 1..=n {
                        let env = member(k);
                        let r = self.region(region, &env);
                        let ex: Option<Vec<RegionId>> =
                            except.iter().map(|e| self.region(e, &env)).collect();
                        match (r, ex) {
                            (Some(r), Some(except)) => {
                                self.start_region_in_workspace(r, &except, region.span());
                                per.push(Start::Random { region: r, except });
                            }
                            _ => break,
                        }
                    }
                    if per.len() == n {
                        starts = Some(per);
                    } else {
                        ok = false;
                    }
                }
                ("start", FieldKind::Assign(ast::Value::Expr(e))) if index.is_some() => {
                    // One point per member, from its number.
                    let mut per = Vec::with_capacity(n);
                    for k in 1..=n {
                        let Some(p) = self.vec3(e, &member(k)) else {
                            break;
                        };
                        self.start_in_workspace(&p, e.span);
                        per.push(Start::Fixed(p));
                    }
                    if per.len() == n {
                        starts = Some(per);
                    } else {
                        ok = false;
                    }
                }
                ("start", FieldKind::In { region, except }) => {
                    let r = self.region(region, &Vec::new());
                    let ex: Vec<Option<RegionId>> =
                        except.iter().map(|e| self.region(e, &Vec::new())).collect();
                    match (r, ex.iter().all(Option::is_some)) {
                        (Some(r), true) => {
                            let except: Vec<RegionId> = ex.into_iter().flatten().collect();
                            self.start_region_in_workspace(r, &except, region.span());
                            starts = Some(vec![Start::Random { region: r, except }; n]);
                        }
                        _ => ok = false,
                    }
                }
                ("start", FieldKind::Assign(ast::Value::Expr(e))) => {
                    if let ExprKind::Name(id) = &e.kind
                        && matches!(
                            self.globals.get(id.name.as_str()),
                            Some((Global::Region(_), _))
                        )
                    {
                        let name = &id.name;
                        self.wrong_kind(
                            e.span,
                            "a region",
                            "a point",
                            Some(format!(
                                "to draw the start from region `{name}`, write `start in {name};`"
                            )),
                        );
                        ok = false;
                        continue;
                    }
                    match self.starts(e, n, fleet_size) {
                        Some(s) => starts = Some(s),
                        None => ok = false,
                    }
                }
                ("vel" | "acc", FieldKind::Assign(ast::Value::Expr(e))) => {
                    match self.bounds(e, fname) {
                        Some(b) if fname == "vel" => vel = b,
                        Some(b) => acc = b,
                        None => ok = false,
                    }
                }
                (_, kind) => {
                    let span = match kind {
                        FieldKind::Assign(ast::Value::Region(r)) => r.span,
                        _ => f.span,
                    };
                    let help = if fname == "start" {
                        "write `start = [x, y, z];` or `start in REGION;`"
                    } else {
                        "write `vel = [lo, hi];`"
                    };
                    self.wrong_kind(span, "a region", "a value", Some(help.into()));
                    ok = false;
                }
            }
        }
        if starts.is_none() && !seen.contains_key("start") {
            let what = if fleet_size.is_some() {
                "fleet"
            } else {
                "agent"
            };
            self.push(
                Diagnostic::new(
                    Code::MissingStart,
                    name.span,
                    format!("{what} `{}` has no start", name.name),
                )
                .label("no `start` field")
                .also(item, "in this block")
                .help("add `start = [x, y, z];` or `start in REGION;`"),
            );
            ok = false;
        }
        if ok { Some((starts?, vel, acc)) } else { None }
    }

    pub(super) fn starts(
        &mut self,
        e: &'a ast::Expr,
        n: usize,
        fleet_size: Option<Span>,
    ) -> Option<Vec<Start>> {
        // A list of vectors: one start per fleet member.
        if let (ExprKind::Vector(items), Some(size_span)) = (&e.kind, fleet_size) {
            if items
                .first()
                .is_some_and(|i| matches!(i.kind, ExprKind::Vector(_)))
            {
                let pts: Vec<Option<Vector3<f64>>> =
                    items.iter().map(|i| self.vec3(i, &Vec::new())).collect();
                if items.len() != n {
                    self.push(
                        Diagnostic::new(Code::StartCount, e.span, format!("{} starts for a fleet of {n}", items.len()))
                            .label("one start per member is needed")
                            .also(size_span, "fleet size")
                            .help("give one `[x, y, z]` per member, or `start in REGION;` for random starts"),
                    );
                    return None;
                }
                let pts: Option<Vec<_>> = pts.into_iter().collect();
                let pts = pts?;
                for p in &pts {
                    self.start_in_workspace(p, e.span);
                }
                return Some(pts.into_iter().map(Start::Fixed).collect());
            }
        }
        let p = self.vec3(e, &Vec::new())?;
        if n > 1 {
            self.push(
                Diagnostic::new(
                    Code::SharedStart,
                    e.span,
                    format!("all {n} members of the fleet start at the same point"),
                )
                .label("one start for every member")
                .help("give a list `start = [[x, y, z], ...];` or `start in REGION;`"),
            );
        }
        self.start_in_workspace(&p, e.span);
        Some(vec![Start::Fixed(p); n])
    }

    pub(super) fn start_in_workspace(&mut self, p: &Vector3<f64>, span: Span) {
        if let Some((lo, hi)) = self.planner.workspace {
            if (0..3).any(|l| p[l] < lo[l] || p[l] > hi[l]) {
                self.push(
                    Diagnostic::new(Code::StartOutsideWorkspace, span, "start is outside the planner's workspace")
                        .label(format!("[{}, {}, {}]", p[0], p[1], p[2]))
                        .help(format!(
                            "the workspace is box([{}, {}, {}], [{}, {}, {}]); every sampled position must stay inside it",
                            lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]
                        )),
                );
            }
        }
    }

    pub(super) fn start_region_in_workspace(
        &mut self,
        r: RegionId,
        except: &[RegionId],
        span: Span,
    ) {
        let (lo, hi) = self.regions[r].shape.bounding_box();
        let Some((wlo, whi)) = self.planner.workspace else {
            if let Some(&e) = except
                .iter()
                .find(|&&e| self.regions[e].shape.covers(&lo, &hi))
            {
                self.push(
                    Diagnostic::new(
                        Code::StartOutsideWorkspace,
                        span,
                        "no start can be drawn from this region",
                    )
                    .label("every point of it is excluded")
                    .help(format!(
                        "`except {}` covers the whole region",
                        super::print::region_name_of(&self.regions, e)
                    )),
                );
            }
            return;
        };
        if (0..3).any(|l| hi[l] < wlo[l] || lo[l] > whi[l]) {
            self.push(
                Diagnostic::new(
                    Code::StartOutsideWorkspace,
                    span,
                    "start region does not meet the planner's workspace",
                )
                .label("no point of this region is in the workspace"),
            );
            return;
        }
        // The part of the region in the workspace (a box around it), all excluded?
        let (blo, bhi) = (lo.sup(&wlo), hi.inf(&whi));
        if let Some(&e) = except
            .iter()
            .find(|&&e| self.regions[e].shape.covers(&blo, &bhi))
        {
            self.push(
                Diagnostic::new(
                    Code::StartOutsideWorkspace,
                    span,
                    "no start can be drawn from this region inside the planner's workspace",
                )
                .label("every point of it in the workspace is excluded")
                .help(format!(
                    "`except {}` covers all of the region that lies in the workspace",
                    super::print::region_name_of(&self.regions, e)
                )),
            );
        }
    }

    /// Warns about a region the mission asks an agent to be in (only under an even number
    /// of negations) that lies wholly outside the workspace.
    pub(super) fn unreachable_regions(&mut self, m: &Mission) {
        let Some((wlo, whi)) = m.planner.workspace else {
            return;
        };
        let roles = crate::sema::roles::region_roles(m);
        for (r, role) in roles.iter().enumerate() {
            if *role != crate::sema::roles::Role::Reach {
                continue;
            }
            let (lo, hi) = m.regions[r].shape.bounding_box();
            if (0..3).any(|l| hi[l] < wlo[l] || lo[l] > whi[l]) {
                self.push(
                    Diagnostic::new(
                        Code::UnreachableRegion,
                        m.regions[r].span,
                        format!(
                            "region `{}` lies outside the planner's workspace",
                            super::print::region_name_of(&m.regions, RegionId(r))
                        ),
                    )
                    .label("no point of this region is in the workspace")
                    .help("the mission asks an agent to be in it, and every plan stays in the workspace: move the region or widen the workspace"),
                );
            }
        }
    }
}
