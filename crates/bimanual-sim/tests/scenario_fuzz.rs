//! Property tests: scenario parsing never panics on arbitrary or corrupted text; it returns a
//! scenario or an error that names the source.

use bimanual_sim::scenario::{BUILT_IN, Scenario};
use proptest::prelude::*;

const SOURCE: &str = "fuzz.toml";

fn check(text: &str) {
    if let Err(e) = Scenario::parse(text, SOURCE) {
        let e = e.to_string();
        assert!(e.starts_with("fuzz.toml: "), "error does not name the source: {e}");
    }
}

/// Values that stress the checks after TOML parsing.
const VALUES: [&str; 18] = [
    "1e308",
    "-1e308",
    "1e309",
    "-0.0",
    "0",
    "nan",
    "-inf",
    "5e-324",
    "\"\"",
    "\"h\u{e9}llo \u{1F916}\"",
    "[]",
    "[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]",
    "[[1], [2]]",
    "{ a = 1 }",
    "true",
    "1979-05-27T07:32:00Z",
    "9223372036854775807",
    "-9223372036854775808",
];

#[derive(Debug, Clone)]
enum Edit {
    /// Replace the value of the `n`-th `key = value` line (modulo their count).
    Value {
        n: usize,
        value: usize,
    },
    Delete {
        at: f64,
        len: usize,
    },
    Duplicate {
        at: f64,
        len: usize,
    },
    Insert {
        at: f64,
        with: String,
    },
    Truncate {
        at: f64,
    },
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        3 => (any::<usize>(), 0..VALUES.len()).prop_map(|(n, value)| Edit::Value { n, value }),
        1 => (0.0..1.0, 0usize..80).prop_map(|(at, len)| Edit::Delete { at, len }),
        1 => (0.0..1.0, 0usize..200).prop_map(|(at, len)| Edit::Duplicate { at, len }),
        1 => (0.0..1.0, "[\\[\\]{}=\"'#., a-z0-9\\n\u{e9}]{0,16}").prop_map(|(at, with)| Edit::Insert { at, with }),
        1 => (0.0..1.0).prop_map(|at| Edit::Truncate { at }),
    ]
}

fn boundary(text: &str, mut i: usize) -> usize {
    i = i.min(text.len());
    while !text.is_char_boundary(i) {
        i -= 1;
    }
    i
}

fn offset(text: &str, at: f64) -> usize {
    boundary(text, (text.len() as f64 * at) as usize)
}

fn apply(text: &mut String, e: &Edit) {
    match e {
        Edit::Value { n, value } => {
            // Byte ranges of the values of `key = value` lines.
            let mut ranges = Vec::new();
            let mut start = 0;
            for line in text.split_inclusive('\n') {
                if let Some(eq) = line.find(" = ") {
                    let value_start = start + eq + 3;
                    ranges.push((value_start, start + line.trim_end().len()));
                }
                start += line.len();
            }
            if !ranges.is_empty() {
                let (i, j) = ranges[n % ranges.len()];
                text.replace_range(i..j.max(i), VALUES[*value]);
            }
        }
        Edit::Delete { at, len } => {
            let i = offset(text, *at);
            let j = boundary(text, i + len);
            text.replace_range(i..j, "");
        }
        Edit::Duplicate { at, len } => {
            let i = offset(text, *at);
            let j = boundary(text, i + len);
            let copy = text[i..j].to_string();
            text.insert_str(j, &copy);
        }
        Edit::Insert { at, with } => {
            let i = offset(text, *at);
            text.insert_str(i, with);
        }
        Edit::Truncate { at } => {
            let i = offset(text, *at);
            text.truncate(i);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_never_panics(text in any::<String>()) {
        check(&text);
    }

    #[test]
    fn toml_like_text_never_panics(text in "([a-z_]{1,8} = [\\[\\]{}0-9.,e\\-\" a-z]{0,12}\n|\\[[a-z.]{1,10}\\]\n){0,12}") {
        check(&text);
    }

    #[test]
    fn mutated_built_in_scenarios_never_panic(which in 0..BUILT_IN.len(), edits in prop::collection::vec(edit(), 1..5)) {
        let mut text = BUILT_IN[which].1.to_string();
        for e in &edits {
            apply(&mut text, e);
        }
        check(&text);
    }
}

#[test]
fn huge_arrays_and_deep_nesting_are_errors() {
    let base = BUILT_IN[0].1;
    let huge = format!("[{}]", vec!["1e308"; 100_000].join(", "));
    let text = base.replace("size_m = [0.4, 0.4, 0.4]", &format!("size_m = {huge}"));
    assert_eq!(
        Scenario::parse(&text, SOURCE).unwrap_err().to_string(),
        "fuzz.toml: payload.size_m: expected 3 numbers, got 100000"
    );
    for depth in [10, 100, 1_000, 10_000] {
        let nested = format!("{}1{}", "[".repeat(depth), "]".repeat(depth));
        check(&base.replace("size_m = [0.4, 0.4, 0.4]", &format!("size_m = {nested}")));
        let tables = format!("x = {}{}", "{ a = ".repeat(depth), "}".repeat(depth));
        check(&format!("{tables}\n{base}"));
    }
    check(&base.replace("mass_kg = 10.0", "mass_kg = -0.0"));
    check(&base.replace("mass_kg = 10.0", "mass_kg = 1e308"));
    check(&base.replace("paper-rmpc", "p\u{e4}per-\u{1F916}"));
}
