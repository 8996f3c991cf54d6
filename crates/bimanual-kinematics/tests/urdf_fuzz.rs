//! Property tests: URDF loading never panics or hangs on arbitrary or corrupted text; it
//! returns a model or an error. The corruptions start from the humanoid URDF so that most
//! cases get past the XML parser and exercise the model checks.

use bimanual_humanoid as humanoid;
use bimanual_kinematics::Robot;
use bimanual_kinematics::urdf::parse;
use proptest::prelude::*;

const ARMS: [(&str, &str, &str); 2] = [("left", "torso", "left_tool"), ("right", "torso", "right_tool")];

/// Values that break numbers in interesting ways.
const BAD_VALUES: [&str; 16] = [
    "nan",
    "NaN",
    "-1",
    "0",
    "-0",
    "1e309",
    "-1e309",
    "inf",
    "-inf",
    "",
    " ",
    "1e-320",
    "abc",
    "1 2 3 4",
    "&amp;",
    "\u{e9}\u{1F916}",
];

/// Loads `text` the two ways the project does; any outcome but a panic is fine.
fn load(text: &str) {
    let parsed = parse(text);
    let robot = Robot::from_urdf_str(text, &ARMS);
    if let Err(e) = &robot {
        assert!(!e.to_string().is_empty());
    }
    // A text that parses as a model but fails as a robot is fine; the reverse is not.
    if robot.is_ok() {
        assert!(parsed.is_ok(), "Robot::from_urdf_str accepted what parse rejects");
    }
}

/// Byte ranges of every attribute value (`="..."`) in `text`.
fn attribute_values(text: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while let Some(k) = text[i..].find("=\"") {
        let start = i + k + 2;
        match text[start..].find('"') {
            Some(len) => {
                out.push((start, start + len));
                i = start + len + 1;
            }
            None => break,
        }
    }
    out
}

#[derive(Debug, Clone)]
enum Edit {
    Delete {
        at: f64,
        len: usize,
    },
    Duplicate {
        at: f64,
        len: usize,
    },
    Replace {
        at: f64,
        len: usize,
        with: String,
    },
    /// Replace the `n`-th attribute value (modulo their count) with a bad value.
    BadValue {
        n: usize,
        value: usize,
    },
    /// Copy the `from`-th attribute value over the `to`-th: link names move between joints,
    /// making loops, second parents and dangling references.
    SwapValue {
        from: usize,
        to: usize,
    },
    Truncate {
        at: f64,
    },
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (0.0..1.0, 0usize..200).prop_map(|(at, len)| Edit::Delete { at, len }),
        (0.0..1.0, 0usize..400).prop_map(|(at, len)| Edit::Duplicate { at, len }),
        (0.0..1.0, 0usize..20, "[<>/=\"' a-z0-9.\\-]{0,12}").prop_map(|(at, len, with)| Edit::Replace {
            at,
            len,
            with
        }),
        (any::<usize>(), 0..BAD_VALUES.len()).prop_map(|(n, value)| Edit::BadValue { n, value }),
        (any::<usize>(), any::<usize>()).prop_map(|(from, to)| Edit::SwapValue { from, to }),
        (0.0..1.0).prop_map(|at| Edit::Truncate { at }),
    ]
}

/// The byte offset at fraction `at` of `text`, moved back to a character boundary.
fn offset(text: &str, at: f64) -> usize {
    let mut i = ((text.len() as f64) * at) as usize;
    i = i.min(text.len());
    while !text.is_char_boundary(i) {
        i -= 1;
    }
    i
}

fn end(text: &str, from: usize, len: usize) -> usize {
    let mut j = (from + len).min(text.len());
    while !text.is_char_boundary(j) {
        j -= 1;
    }
    j
}

fn apply(text: &mut String, e: &Edit) {
    match e {
        Edit::Delete { at, len } => {
            let i = offset(text, *at);
            let j = end(text, i, *len);
            text.replace_range(i..j, "");
        }
        Edit::Duplicate { at, len } => {
            let i = offset(text, *at);
            let j = end(text, i, *len);
            let copy = text[i..j].to_string();
            text.insert_str(j, &copy);
        }
        Edit::Replace { at, len, with } => {
            let i = offset(text, *at);
            let j = end(text, i, *len);
            text.replace_range(i..j, with);
        }
        Edit::BadValue { n, value } => {
            let values = attribute_values(text);
            if !values.is_empty() {
                let (i, j) = values[n % values.len()];
                text.replace_range(i..j, BAD_VALUES[*value]);
            }
        }
        Edit::SwapValue { from, to } => {
            let values = attribute_values(text);
            if !values.is_empty() {
                let (fi, fj) = values[from % values.len()];
                let (ti, tj) = values[to % values.len()];
                let v = text[fi..fj].to_string();
                text.replace_range(ti..tj, &v);
            }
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
        load(&text);
    }

    #[test]
    fn xml_like_text_never_panics(text in "(<[a-z/!?\\-\\[]{0,3}( [a-z]{1,6}=[\"'][a-z0-9. \\-]{0,6}[\"'])*/?>|[a-z <>\"'=/]){0,40}") {
        load(&text);
    }

    #[test]
    fn mutated_humanoid_never_panics(edits in prop::collection::vec(edit(), 1..6)) {
        let mut text = humanoid::URDF.to_string();
        for e in &edits {
            apply(&mut text, e);
        }
        load(&text);
    }
}

#[test]
fn the_unmutated_humanoid_loads() {
    Robot::from_urdf_str(humanoid::URDF, &ARMS).unwrap();
}
