//! A YAML writer that lays values out as PyYAML's `yaml.dump(..., default_flow_style=False)`
//! does (keys sorted, indentless lists, `- - ` for nested lists, floats as Python's
//! `repr`), so a stats file reads line for line like the reference's.

/// A value to write.
#[derive(Clone, Debug, PartialEq)]
pub enum Yaml {
    /// A float, written as PyYAML writes a Python float.
    Float(f64),
    /// An integer.
    Int(i64),
    /// A string, always single-quoted (so `'08'` stays a string).
    Str(String),
    /// A block list.
    Seq(Vec<Yaml>),
    /// A block mapping; written with its keys sorted, as PyYAML's default does.
    Map(Vec<(String, Yaml)>),
}

impl Yaml {
    /// A list of floats.
    pub fn floats(v: &[f64]) -> Self {
        Yaml::Seq(v.iter().map(|&x| Yaml::Float(x)).collect())
    }

    /// The document text.
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        match self {
            Yaml::Map(m) if !m.is_empty() => map(&mut out, m, 0, false),
            Yaml::Seq(s) if !s.is_empty() => seq(&mut out, s, 0, false),
            v => {
                out.push_str(&scalar(v));
                out.push('\n');
            }
        }
        out
    }
}

fn scalar(v: &Yaml) -> String {
    match v {
        Yaml::Float(x) => py_float(*x),
        Yaml::Int(i) => i.to_string(),
        Yaml::Str(s) => format!("'{}'", s.replace('\'', "''")),
        Yaml::Seq(_) => "[]".into(),
        Yaml::Map(_) => "{}".into(),
    }
}

fn is_block(v: &Yaml) -> bool {
    matches!(v, Yaml::Seq(s) if !s.is_empty()) || matches!(v, Yaml::Map(m) if !m.is_empty())
}

fn map(out: &mut String, entries: &[(String, Yaml)], indent: usize, inline_first: bool) {
    let mut sorted: Vec<&(String, Yaml)> = entries.iter().collect();
    sorted.sort_by(|a, b| a.0.cmp(&b.0));
    for (i, (k, v)) in sorted.into_iter().enumerate() {
        if i > 0 || !inline_first {
            out.push_str(&" ".repeat(indent));
        }
        out.push_str(k);
        out.push(':');
        match v {
            Yaml::Seq(s) if !s.is_empty() => {
                out.push('\n');
                seq(out, s, indent, false);
            }
            Yaml::Map(m) if !m.is_empty() => {
                out.push('\n');
                map(out, m, indent + 2, false);
            }
            v => {
                out.push(' ');
                out.push_str(&scalar(v));
                out.push('\n');
            }
        }
    }
}

fn seq(out: &mut String, items: &[Yaml], indent: usize, inline_first: bool) {
    for (i, v) in items.iter().enumerate() {
        if i > 0 || !inline_first {
            out.push_str(&" ".repeat(indent));
        }
        out.push_str("- ");
        match v {
            Yaml::Seq(s) if is_block(v) => seq(out, s, indent + 2, true),
            Yaml::Map(m) if is_block(v) => map(out, m, indent + 2, true),
            v => {
                out.push_str(&scalar(v));
                out.push('\n');
            }
        }
    }
}

/// A float as PyYAML writes it: Python's `repr` (shortest round-trip digits, exponent
/// form below 1e-4 and from 1e16 on), `.0` added to a bare exponent form, `.nan`,
/// `.inf`, `-.inf`.
pub fn py_float(x: f64) -> String {
    if x.is_nan() {
        return ".nan".into();
    }
    if x.is_infinite() {
        return if x > 0.0 { ".inf" } else { "-.inf" }.into();
    }
    let sign = if x.is_sign_negative() { "-" } else { "" };
    if x == 0.0 {
        return format!("{sign}0.0");
    }
    // Rust's `{:e}` gives the shortest round-trip digits, as Python's repr does.
    let e = format!("{:e}", x.abs());
    let (mant, exp) = e.split_once('e').unwrap_or((&e, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let digits: String = mant.chars().filter(|c| c.is_ascii_digit()).collect();
    let decpt = exp + 1;
    let body = if decpt > -4 && decpt <= 16 {
        let d = decpt as isize;
        let len = digits.len() as isize;
        if d <= 0 {
            format!("0.{}{digits}", "0".repeat((-d) as usize))
        } else if d >= len {
            format!("{digits}{}.0", "0".repeat((d - len) as usize))
        } else {
            format!("{}.{}", &digits[..d as usize], &digits[d as usize..])
        }
    } else {
        let frac = if digits.len() > 1 {
            format!(".{}", &digits[1..])
        } else {
            ".0".to_string()
        };
        let es = if exp < 0 { '-' } else { '+' };
        format!("{}{frac}e{es}{:02}", &digits[..1], exp.abs())
    };
    format!("{sign}{body}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_read_like_pyyaml() {
        // yaml.dump(x) for each x, by PyYAML 6 on CPython 3.11.
        for (x, want) in [
            (0.1, "0.1"),
            (1.0, "1.0"),
            (100.0, "100.0"),
            (1e-5, "1.0e-05"),
            (1.5e-7, "1.5e-07"),
            (0.0001, "0.0001"),
            (1e16, "1.0e+16"),
            (1234567890123456.0, "1234567890123456.0"),
            (-2.5, "-2.5"),
            (0.30000000000000004, "0.30000000000000004"),
            (f64::NAN, ".nan"),
            (f64::NEG_INFINITY, "-.inf"),
            (0.0, "0.0"),
        ] {
            assert_eq!(py_float(x), want, "{x}");
        }
    }

    #[test]
    fn layout_is_pyyamls() {
        let doc = Yaml::Map(vec![
            ("mean".into(), Yaml::floats(&[1.0, 2.0])),
            (
                "chamfer_distances".into(),
                Yaml::Seq(vec![Yaml::floats(&[0.5, 0.25]), Yaml::floats(&[3.0])]),
            ),
            (
                "info".into(),
                Yaml::Map(vec![
                    ("seq".into(), Yaml::Str("08".into())),
                    ("n".into(), Yaml::Int(3)),
                    (
                        "rows".into(),
                        Yaml::Seq(vec![Yaml::Map(vec![
                            ("b".into(), Yaml::Int(1)),
                            ("a".into(), Yaml::floats(&[1.0])),
                        ])]),
                    ),
                    ("none".into(), Yaml::Seq(vec![])),
                ]),
            ),
        ]);
        assert_eq!(
            doc.to_text(),
            "chamfer_distances:\n- - 0.5\n  - 0.25\n- - 3.0\ninfo:\n  n: 3\n  none: []\n  rows:\n  - a:\n    - 1.0\n    b: 1\n  seq: '08'\nmean:\n- 1.0\n- 2.0\n"
        );
    }
}
