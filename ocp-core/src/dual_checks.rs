//! Checks shared by the unit tests of the framework's dual numbers ([`crate::jet`],
//! [`crate::hyperjet`]): every operation and elementary function against `num-dual`'s type.

/// Runs every operation and elementary function on the framework's numbers `a`, `b`, `c`, `s`
/// and on `num-dual`'s `da`, `db`, `dc`, `ds` (the same values and derivatives), comparing each
/// result with `same(what, ours, theirs)`. `c` must be positive and `s` inside `(-1, 1)`.
macro_rules! check_every_operation {
    ($same:ident, $a:expr, $da:expr, $b:expr, $db:expr, $c:expr, $dc:expr, $s:expr, $ds:expr) => {{
        let same = $same;
        let (a, da, b, db, c, dc, s, ds) = ($a, $da, $b, $db, $c, $dc, $s, $ds);
        same("add", a + b, da + db);
        same("sub", a - b, da - db);
        same("mul", a * b, da * db);
        same("div", a / b, da / db);
        same("add f", a + 2.5, da + 2.5);
        same("sub f", a - 2.5, da - 2.5);
        same("mul f", a * 2.5, da * 2.5);
        same("div f", a / 2.5, da / 2.5);
        same("neg", -a, -da);
        same("recip", a.recip(), da.recip());
        for n in [0, 1, 2, 3, -2, 5] {
            same(&format!("powi {n}"), c.powi(n), dc.powi(n));
        }
        for n in [0.0, 1.0, 2.0, 0.5, -1.5, 3.25] {
            same(&format!("powf {n}"), c.powf(n), dc.powf(n));
        }
        same("sqrt", c.sqrt(), dc.sqrt());
        same("cbrt", b.cbrt(), db.cbrt());
        same("exp", b.exp(), db.exp());
        same("exp2", b.exp2(), db.exp2());
        same("exp_m1", a.exp_m1(), da.exp_m1());
        same("ln", c.ln(), dc.ln());
        same("log", c.log(3.0), dc.log(3.0));
        same("log2", c.log2(), dc.log2());
        same("log10", c.log10(), dc.log10());
        same("ln_1p", a.ln_1p(), da.ln_1p());
        same("sin", b.sin(), db.sin());
        same("cos", b.cos(), db.cos());
        same("tan", b.tan(), db.tan());
        let ((xs, xc), (ns, nc)) = (b.sin_cos(), db.sin_cos());
        same("sin_cos.0", xs, ns);
        same("sin_cos.1", xc, nc);
        same("asin", s.asin(), ds.asin());
        same("acos", s.acos(), ds.acos());
        same("atan", b.atan(), db.atan());
        same("atan2", a.atan2(b), da.atan2(db));
        same("sinh", b.sinh(), db.sinh());
        same("cosh", b.cosh(), db.cosh());
        same("tanh", b.tanh(), db.tanh());
        same("asinh", b.asinh(), db.asinh());
        same("acosh", c.acosh(), dc.acosh());
        same("atanh", s.atanh(), ds.atanh());
        same("sph_j0", b.sph_j0(), db.sph_j0());
        same("sph_j1", b.sph_j1(), db.sph_j1());
        same("sph_j2", b.sph_j2(), db.sph_j2());
        same("abs", b.abs(), db.abs());
        same("signum", b.signum(), db.signum());
        same("mul_add", a.mul_add(b, c), da.mul_add(db, dc));
        same("powd", c.powd(a), dc.powd(da));
        same("sum", [a, b, c].iter().sum(), [da, db, dc].iter().sum());
        same(
            "product",
            [a, b, c].into_iter().product(),
            [da, db, dc].into_iter().product(),
        );
        let mut x = a;
        let mut dx = da;
        x += b;
        dx += db;
        x *= c;
        dx *= dc;
        x -= s;
        dx -= ds;
        x /= b;
        dx /= db;
        x *= 1.5;
        dx *= 1.5;
        same("assignments", x, dx);
        assert!(a > b && a < 0.5 && a == 0.37);
    }};
}
