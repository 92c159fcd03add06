//! The checked form of small formulas: precedence, associativity, quantifier and macro
//! expansion, constant folding.

const PRELUDE: &str = "
region G = box([0, 0, 0], [1, 1, 1]);
region H = ball([0, 0, 1], 0.5);
fleet q[3] { start in G; }
agent a { start = [0, 0, 0]; }
agent b { start = [1, 1, 1]; }
param p = 2;
let reach(d, R, T) = eventually[0, T] (d in R);
let near(x, y) = dist(x, y) <= p;
";

const CASES: &[&str] = &[
    "a in G || b in G && a.x > 1",
    "(a in G || b in G) && a.x > 1",
    "a in G -> b in G -> a.x >= 0",
    "a in G <-> b in G || a in H",
    "!a in G && b in G",
    "not a in G or b in G",
    "G[0, 1] a in G && F[0, 2] b in G",
    "always[0, 1] eventually[0, 2] a in G",
    "G[0,2]F[0,1] a in G",
    "a in G U[0, 1] b in G && a.x >= 0",
    "a in G until[0, 1] (b in G U[0, 2] a in H)",
    "!(a in G) U[1, 2] b in G",
    "forall d in q: d in G && d.z <= 1",
    "(forall d in q: d in G) && a in G",
    "forall pair (x, y) in q: dist(x, y) >= 0.2",
    "exists d in {a, b}: d in H",
    "forall d in agents: d.vel.z <= 0.5",
    "exists pair (x, y) in {a, q[2], b}: dist_inf(x, y) <= 1",
    "(a in G && b in G) && (a in H && (b in H && q[1] in G))",
    "a.x - 2 * b.x + p >= 1",
    "norm(a.pos - b.pos) <= 3 && norm_inf(a.vel) <= 0.5",
    "abs(a.vel.x) <= 0.5 * p && min(a.x, b.x, 3) >= p / 4",
    "(a.pos - [1, 2, 3]).z >= -(p + 1)",
    "a in box([0, 0, 0], [2, 2, 2]) && b in ball([1, 1, 1], p)",
    "G[500ms, 2s] a in G && F[0, p] b in G",
    "true && false || a in G",
    "reach(a, G, 3) && reach(q[2], H, p)",
    "forall d in q: near(d, a)",
    "G[0, 1] (a.acc.z >= -9.81 / p)",
];

#[test]
fn checked_forms() {
    let mut out = String::new();
    for case in CASES {
        let src = format!("{PRELUDE}mission {case};\n");
        let res = stlc::compile(&src, &Default::default());
        let errors: Vec<String> = res
            .diagnostics
            .iter()
            .filter(|d| d.is_error())
            .map(|d| d.message.clone())
            .collect();
        assert!(errors.is_empty(), "{case}: {errors:?}");
        let m = res.mission.unwrap();
        out.push_str(&format!(
            "{case}\n  => {}\n  horizon {} s\n",
            stlc::sema::print::formula(&m, &m.formula),
            m.horizon
        ));
    }
    snap!("checked_forms", out);
}

#[test]
fn index_quantifiers_expand_like_their_members() {
    // `forall i in 1..count(q)` with `q[i]` is `forall d in q` with `d`; pairs of indices are
    // pairs of members; the index is a number wherever a number may be.
    assert_eq!(
        checked("forall i in 1..count(q): q[i] in G"),
        checked("forall d in q: d in G")
    );
    assert_eq!(
        checked("forall pair (i, j) in 1..count(q): dist(q[i], q[j]) >= 0.2"),
        checked("forall pair (x, y) in q: dist(x, y) >= 0.2")
    );
    assert_eq!(
        checked("forall i in 1..2: q[i + 1].x >= i * p"),
        checked("q[2].x >= 2 && q[3].x >= 4")
    );
    assert_eq!(
        checked("exists i in 2..3: q[i] in box([i, 0, 0], [i + 1, 1, 1])"),
        checked("q[2] in box([2, 0, 0], [3, 1, 1]) || q[3] in box([3, 0, 0], [4, 1, 1])")
    );
    assert_eq!(checked("G[0, count(q)] a in G"), checked("G[0, 3] a in G"));
    // An empty range: `forall` is true, `exists` false.
    assert_eq!(checked("forall i in 1..0: q[i] in G"), checked("true"));
    assert_eq!(checked("exists i in 3..2: q[i] in G"), checked("false"));
    // `1.` is still a number.
    assert_eq!(checked("a.x >= 1."), checked("a.x >= 1"));
}

#[test]
fn index_quantifiers_follow_the_fleet_size() {
    let src =
        format!("{PRELUDE}mission forall i in 1..count(q) - 1: G[0, 1] q[i].x <= q[i + 1].x;\n");
    for n in [1, 2, 5] {
        let m = stlc::compile(&src, &stlc::sema::Options { agents: Some(n) })
            .mission
            .unwrap();
        let got = stlc::sema::print::formula(&m, &m.formula);
        assert_eq!(got.matches("G[0, 1]").count(), n - 1, "{n}: {got}");
    }
}

#[test]
fn index_quantifier_errors_are_located() {
    let codes = |formula: &str| -> Vec<(String, String)> {
        let src = format!("{PRELUDE}mission {formula};\n");
        let out = stlc::compile(&src, &Default::default());
        assert!(out.mission.is_none(), "{formula}: accepted");
        out.diagnostics
            .iter()
            .filter(|d| d.is_error())
            .map(|d| {
                let sp = d.primary.as_ref().expect("a located diagnostic").span;
                (
                    d.code.as_str().to_string(),
                    src[sp.start..sp.end].to_string(),
                )
            })
            .collect()
    };
    assert_eq!(
        codes("forall i in 1..2.5: q[1] in G"),
        vec![("stlc::bad-range".into(), "2.5".into())]
    );
    assert_eq!(
        codes("forall i in -999999..999999: a in G"),
        vec![("stlc::bad-range".into(), "-999999..999999".into())]
    );
    // The last instance reads past the fleet: reported once, at the index.
    let e = codes("forall i in 1..count(q): q[i + 1] in G");
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!(e[0].0, "stlc::index-out-of-range");
    // `count` takes a fleet.
    assert_eq!(codes("G[0, count(G)] a in G")[0].0, "stlc::wrong-kind");
    assert_eq!(codes("G[0, count(nope)] a in G")[0].0, "stlc::unknown-name");
}

#[test]
fn a_fleets_index_gives_each_member_its_start() {
    let src = "planner { tau = 1s; dt = 0.1s; }\n\
               fleet u[3] (i) { start = [(i - 1) * 0.5, 0, 1]; }\n\
               fleet w[2] (j) { start in box([j, 2, 0.5], [j + 0.5, 2.5, 1]); }\n\
               mission true;\n";
    let out = stlc::compile(src, &Default::default());
    assert!(out.diagnostics.is_empty(), "{:?}", out.diagnostics);
    let m = out.mission.unwrap();
    let fixed: Vec<[f64; 3]> = m.agents[..3]
        .iter()
        .map(|a| match a.start {
            stlc::sema::Start::Fixed(p) => [p[0], p[1], p[2]],
            _ => panic!("a fixed start"),
        })
        .collect();
    assert_eq!(
        fixed,
        vec![[0.0, 0.0, 1.0], [0.5, 0.0, 1.0], [1.0, 0.0, 1.0]]
    );
    let boxes: Vec<f64> = m.agents[3..]
        .iter()
        .map(|a| match &a.start {
            stlc::sema::Start::Random { region, .. } => match m.regions[region.0].shape {
                stlc::sema::Shape::Box { lo, .. } => lo[0],
                _ => panic!("a box"),
            },
            _ => panic!("a random start"),
        })
        .collect();
    assert_eq!(boxes, vec![1.0, 2.0]);
    // `--agents` resizes an indexed fleet too.
    let src =
        "planner { tau = 1s; dt = 0.1s; }\nfleet u[3] (i) { start = [i, 0, 1]; }\nmission true;\n";
    let m = stlc::compile(src, &stlc::sema::Options { agents: Some(5) })
        .mission
        .unwrap();
    assert_eq!(m.agents.len(), 5);
    assert!(matches!(m.agents[4].start, stlc::sema::Start::Fixed(p) if p[0] == 5.0));
    // An error in a member's start is reported once.
    let out = stlc::compile(
        "fleet u[4] (i) { start = [1 / (i - 2), 0, 1]; }\nmission true;\n",
        &Default::default(),
    );
    let errors: Vec<_> = out.diagnostics.iter().filter(|d| d.is_error()).collect();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert_eq!(errors[0].code.as_str(), "stlc::division-by-zero");
}

fn checked(formula: &str) -> String {
    let src = format!("{PRELUDE}mission {formula};\n");
    let res = stlc::compile(&src, &Default::default());
    let m = res
        .mission
        .unwrap_or_else(|| panic!("{formula}: {:?}", res.diagnostics));
    stlc::sema::print::formula(&m, &m.formula)
}

#[test]
fn letter_forms_and_keywords_mean_the_same() {
    let pairs = [
        ("always[0, 1] a in G", "G[0, 1] a in G"),
        ("eventually[0, 1] a in G", "F[0, 1] a in G"),
        ("a in G until[0, 1] b in G", "a in G U[0, 1] b in G"),
        ("not a in G", "!a in G"),
        ("a in G and b in G", "a in G && b in G"),
        ("a in G or b in G", "a in G || b in G"),
        ("a in G implies b in G", "a in G -> b in G"),
        ("a in G iff b in G", "a in G <-> b in G"),
        ("a.x < 1", "a.x <= 1"),
        ("a.x > 1", "a.x >= 1"),
        ("G[0,2]F[0,1] a in G", "G[0, 2] F[0, 1] a in G"),
        (
            "a.x >= 0 /* c */ && // line\n a.y >= 0",
            "a.x >= 0 && a.y >= 0",
        ),
    ];
    for (x, y) in pairs {
        assert_eq!(checked(x), checked(y), "{x} vs {y}");
    }
}

#[test]
fn regrouping_and_or_gives_the_same_checked_formula() {
    assert_eq!(
        checked("(a in G && b in G) && a in H"),
        checked("a in G && (b in G && a in H)")
    );
    assert_eq!(
        checked("(a in G || b in G) || a in H"),
        checked("a in G || (b in G || a in H)")
    );
}

#[test]
fn regions_and_letters_may_be_called_g_f_u() {
    let src = "region U = box([0, 0, 0], [1, 1, 1]);\nregion F = box([2, 2, 0], [3, 3, 1]);\nagent G { start = [0, 0, 2]; }\nmission G[0, 8] !(G in U) && F[0, 8] (G in F);\n";
    let res = stlc::compile(src, &Default::default());
    let m = res.mission.unwrap();
    assert_eq!(
        stlc::sema::print::formula(&m, &m.formula),
        "(G[0, 8] !(G in U)) && (F[0, 8] (G in F))"
    );
}

#[test]
fn durations_and_numbers() {
    let src = "param t = 1500ms;\nparam s = .5;\nparam e = 2.5E-1;\nagent a { start = [0, 0, 0]; }\nplanner { tau = 0.5s; dt = 50ms; }\nmission eventually[s, t] a.x >= e;\n";
    let m = stlc::compile(src, &Default::default()).mission.unwrap();
    assert_eq!(
        stlc::sema::print::formula(&m, &m.formula),
        "F[0.5, 1.5] (a.pos.x >= 0.25)"
    );
    assert_eq!(m.horizon, 1.5);
    assert_eq!(m.segments, 3);
    assert_eq!(m.samples, 31);
}

#[test]
fn horizon_follows_the_contract() {
    // G[a,b] A: b + hrz(A); A U[a,b] B: b + max(hrz(A), hrz(B)); boolean operators: the maximum.
    let cases = [
        ("a.x >= 0", 0.0, 1),
        ("G[0, 2] F[1, 3] a in G", 5.0, 5),
        ("(G[0, 1] a in G) U[0, 2] (F[0, 4] b in G)", 6.0, 6),
        ("F[0, 2.5] a in G || G[0, 1] b in G", 2.5, 3),
        ("!(F[0, 7] a in G) -> a in H", 7.0, 7),
    ];
    for (f, hrz, n) in cases {
        let src = format!("{PRELUDE}mission {f};\n");
        let m = stlc::compile(&src, &Default::default()).mission.unwrap();
        assert_eq!(
            (m.horizon, m.segments, m.samples),
            (hrz, n, n * 20 + 1),
            "{f}"
        );
    }
}
