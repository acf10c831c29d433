//! Text mutations for the loader fuzzers (scenes/tests/fuzz.rs, pipeline/tests/fuzz_variant.rs).
//!
//! The fuzzers start from the seed files in `scenes/fuzz/corpus/` and apply a few structured
//! mutations: line edits (delete, duplicate, swap, insert a hostile line), token
//! replacements with values that break parsers (NaN, infinities, huge and negative
//! integers, broken face syntax, TOML punctuation), character insertions (NUL, BOM, quotes,
//! CR) and truncation. Structured edits reach far deeper into a line-based format than byte
//! flips do, and proptest shrinks a failure to a short list of edits.
#![allow(dead_code)]

use proptest::prelude::*;

/// Tokens that have broken parsers before: non-finite and out-of-range numbers, index
/// syntax, TOML punctuation, and empty strings.
pub const HOSTILE_TOKENS: &[&str] = &[
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e39",
    "-1e39",
    "1e-45",
    "0",
    "-0",
    "1",
    "-1",
    "3",
    "-3",
    "2147483648",
    "4294967295",
    "4294967296",
    "18446744073709551616",
    "99999999999999999999999",
    "-99999",
    "1/2/3",
    "1//1",
    "1/1",
    "//",
    "/",
    "0/0/0",
    "-4/-4/-4",
    "abc",
    "",
    "#",
    "\"",
    "'",
    "[",
    "]",
    "[[",
    "=",
    "{",
    "}",
    ",",
    "0x10",
    "true",
    "false",
    "[1,2]",
    "[1,2,3,4]",
    "[nan, 0, 0]",
    "[]",
    "\"str\"",
    "\"\"",
    "1.5.5",
    "é",
];

/// Whole lines for the OBJ/MTL/TOML grammars that a loader must refuse or survive.
pub const HOSTILE_LINES: &[&str] = &[
    "f 1 2",
    "f 0 0 0",
    "f 1 1 1",
    "f -100 -200 -300",
    "f 1/99/1 2/1/1 3/1/1",
    "f 1//99 2//1 3//1",
    "f 1 2 3 4 5 6 7 8 9 10",
    "v nan 0 0",
    "v 1e39 0 0",
    "v 0 0",
    "v 1 2 3 4 5",
    "vn 0 0 0",
    "vn nan nan nan",
    "vt",
    "usemtl nope",
    "usemtl",
    "mtllib missing.mtl",
    "mtllib",
    "mtllib ../../../../etc/passwd",
    "o",
    "g",
    "s off",
    "newmtl",
    "newmtl white",
    "Kd -1 2 nan",
    "Ke inf inf inf",
    "Ns -5",
    "Ni 0",
    "Ni nan",
    "illum 99",
    "Tf",
    "[[mesh]]",
    "[[light]]",
    "[camera]",
    "[film]",
    "width = 0",
    "height = -1",
    "width = 100000000",
    "vfov = 0",
    "vfov = 180",
    "radius = -1",
    "segments = 0",
    "segments = 4294967295",
    "file = \"nope.obj\"",
    "file = \"\"",
    "shape = \"torus\"",
    "type = \"spot\"",
    "material = \"nope\"",
    "scale = [0, 0, 0]",
    "translate = [nan, 0, 0]",
    "eye = [0, 0, 0]",
    "target = [0, 0, 0]",
    "up = [0, 0, 0]",
    "max_depth = 0",
    "max_depth = 4294967296",
    "rays = 0",
    "rays = 1000000",
    "paths = 0",
    "leaf_list = 0",
    "integrator = \"nope\"",
    "accel = 3",
    "seed = -1",
    "[path]",
    "[shadow]",
    "[nope]",
    "nope = 1",
    "\u{feff}",
    "\0",
];

/// Characters inserted at random places.
pub const HOSTILE_CHARS: &[char] = &[
    '\0', '\u{feff}', '"', '\'', '[', ']', '=', '\r', '\n', '\t', '#', '/', '-', '.', 'e', 'é',
    '\u{202e}',
];

#[derive(Clone, Debug)]
pub enum Mutation {
    DeleteLine(usize),
    DuplicateLine(usize),
    SwapLines(usize, usize),
    InsertLine(usize, usize),
    ReplaceToken(usize, usize, usize),
    RandomNumber(usize, usize, f64),
    InsertChar(usize, usize),
    Truncate(usize),
}

pub fn mutation() -> impl Strategy<Value = Mutation> {
    let big = 1usize << 16;
    prop_oneof![
        (0..big).prop_map(Mutation::DeleteLine),
        (0..big).prop_map(Mutation::DuplicateLine),
        (0..big, 0..big).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
        (0..big, 0..HOSTILE_LINES.len()).prop_map(|(a, b)| Mutation::InsertLine(a, b)),
        (0..big, 0..8usize, 0..HOSTILE_TOKENS.len())
            .prop_map(|(a, b, c)| Mutation::ReplaceToken(a, b, c)),
        (0..big, 0..8usize, any::<f64>()).prop_map(|(a, b, c)| Mutation::RandomNumber(a, b, c)),
        (0..big * 16, 0..HOSTILE_CHARS.len()).prop_map(|(a, b)| Mutation::InsertChar(a, b)),
        (0..big * 16).prop_map(Mutation::Truncate),
    ]
}

/// Up to `n` mutations.
pub fn mutations(n: usize) -> impl Strategy<Value = Vec<Mutation>> {
    proptest::collection::vec(mutation(), 1..=n)
}

fn replace_token(line: &str, k: usize, new: &str) -> String {
    let toks: Vec<&str> = line.split_whitespace().collect();
    if toks.is_empty() {
        return new.to_string();
    }
    let k = k % toks.len();
    toks.iter()
        .enumerate()
        .map(|(i, t)| if i == k { new } else { t })
        .collect::<Vec<_>>()
        .join(" ")
}

fn char_boundary(s: &str, pos: usize) -> usize {
    let mut p = pos % (s.len() + 1);
    while !s.is_char_boundary(p) {
        p -= 1;
    }
    p
}

/// Apply the mutations in order.
pub fn apply(text: &str, muts: &[Mutation]) -> String {
    let mut s = text.to_string();
    for m in muts {
        let mut lines: Vec<String> = s.split('\n').map(str::to_string).collect();
        let n = lines.len().max(1);
        match *m {
            Mutation::DeleteLine(i) => {
                if !lines.is_empty() {
                    lines.remove(i % lines.len());
                }
            }
            Mutation::DuplicateLine(i) => {
                if !lines.is_empty() {
                    let l = lines[i % lines.len()].clone();
                    lines.insert(i % lines.len(), l);
                }
            }
            Mutation::SwapLines(a, b) => {
                if !lines.is_empty() {
                    let len = lines.len();
                    lines.swap(a % len, b % len);
                }
            }
            Mutation::InsertLine(i, k) => {
                let at = i % (lines.len() + 1);
                lines.insert(at, HOSTILE_LINES[k].to_string());
            }
            Mutation::ReplaceToken(i, t, k) => {
                let i = i % n;
                if i < lines.len() {
                    lines[i] = replace_token(&lines[i], t, HOSTILE_TOKENS[k]);
                }
            }
            Mutation::RandomNumber(i, t, x) => {
                let i = i % n;
                if i < lines.len() {
                    lines[i] = replace_token(&lines[i], t, &format!("{x}"));
                }
            }
            Mutation::InsertChar(pos, k) => {
                let p = char_boundary(&s, pos);
                s.insert(p, HOSTILE_CHARS[k]);
                continue;
            }
            Mutation::Truncate(pos) => {
                let p = char_boundary(&s, pos);
                s.truncate(p);
                continue;
            }
        }
        s = lines.join("\n");
    }
    s
}
