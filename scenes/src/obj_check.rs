//! A line validator for OBJ text. It runs before tobj so that every error names its line
//! (tobj's errors carry none, and a few inputs make tobj panic), and it notes the inputs
//! that tobj would load inconsistently so `sanitize` can rewrite them first:
//! - faces with and without normals in one object (tobj's single index would misalign the
//!   normals): the object is split by re-emitting its `o`/`g` line where the kind changes;
//! - `l` polylines (tobj would turn those with 3+ points into faces): blanked;
//! - vertex colours and trailing `#` comments on data lines: dropped;
//! - `usemtl`/`mtllib` not in the form `keyword name`: normalised.

use crate::SceneError;

pub(crate) struct ObjCheck {
    /// `mtllib` lines: (line number, library name as tobj will pass it to the loader).
    pub mtllibs: Vec<(usize, String)>,
    /// Triangles after fan triangulation.
    pub triangles: usize,
    /// The text must go through `sanitize` before tobj.
    pub needs_sanitize: bool,
    /// 0-based line indices before which the current group line is repeated.
    splits: Vec<usize>,
}

/// The lines of a text as `BufRead::lines` yields them (so line numbers agree with tobj's).
pub(crate) fn lines(text: &str) -> impl Iterator<Item = &str> {
    let body = text.strip_suffix('\n').unwrap_or(text);
    let mut it = body.split('\n').map(|l| l.strip_suffix('\r').unwrap_or(l));
    let empty = text.is_empty();
    std::iter::from_fn(move || if empty { None } else { it.next() })
}

fn strip_comment(line: &str) -> (&str, bool) {
    // A byte search (memchr) is much faster than `str::find` on the millions of data lines.
    if !line.as_bytes().contains(&b'#') {
        return (line, false);
    }
    match line.find('#') {
        Some(p) => (&line[..p], true),
        None => (line, false),
    }
}

/// Parse one finite number; `what` names the statement for the message.
pub(crate) fn number(tok: &str, what: &str) -> Result<f32, String> {
    match tok.parse::<f32>() {
        Ok(x) if x.is_finite() => Ok(x),
        Ok(_) => Err(format!("non-finite number '{tok}' in {what}")),
        Err(_) => Err(format!("bad number '{tok}' in {what}")),
    }
}

/// Up to N numbers of a statement; returns how many there were, or an error for more.
fn numbers<const N: usize>(
    toks: std::str::SplitWhitespace<'_>,
    what: &str,
) -> Result<([f32; N], usize), String> {
    let mut vals = [0.0f32; N];
    let mut n = 0;
    for tok in toks {
        if n == N {
            return Err(format!("{what} has more than {N} numbers"));
        }
        vals[n] = number(tok, what)?;
        n += 1;
    }
    Ok((vals, n))
}

/// Resolve and range-check one index of a face vertex (1-based, or negative = relative).
fn index(tok: &str, count: usize, what: &str, of: &str) -> Result<(), String> {
    let x: isize = tok.parse().map_err(|_| format!("bad {what} '{tok}'"))?;
    if x == 0 {
        return Err(format!("{what} 0 is invalid (indices start at 1)"));
    }
    if x.unsigned_abs() > count {
        return Err(format!("{what} {x} out of range ({count} {of})"));
    }
    Ok(())
}

/// Check one face vertex `v`, `v/vt`, `v//vn` or `v/vt/vn`; returns whether it has a normal.
fn face_vertex(tok: &str, nv: usize, nvt: usize, nvn: usize) -> Result<bool, String> {
    // Split at the (at most two) slashes by hand: this runs for every face vertex.
    let b = tok.as_bytes();
    let mut cut = [b.len(); 2];
    let mut slashes = 0;
    for (i, &c) in b.iter().enumerate() {
        if c == b'/' {
            if slashes == 2 {
                return Err(format!("bad face vertex '{tok}'"));
            }
            cut[slashes] = i;
            slashes += 1;
        }
    }
    let v = &tok[..cut[0]];
    let vt = if slashes >= 1 {
        &tok[cut[0] + 1..cut[1]]
    } else {
        ""
    };
    let vn = if slashes == 2 { &tok[cut[1] + 1..] } else { "" };
    if v.is_empty() {
        return Err(format!("bad face vertex '{tok}'"));
    }
    index(v, nv, "face index", "vertices")?;
    if !vt.is_empty() {
        index(vt, nvt, "texture index", "texture coordinates")?;
    }
    if !vn.is_empty() {
        index(vn, nvn, "normal index", "normals")?;
    }
    Ok(!vn.is_empty())
}

pub(crate) fn check_obj(file: &str, text: &str) -> Result<ObjCheck, SceneError> {
    let mut check = ObjCheck {
        mtllibs: Vec::new(),
        triangles: 0,
        needs_sanitize: false,
        splits: Vec::new(),
    };
    let (mut nv, mut nvt, mut nvn) = (0usize, 0usize, 0usize);
    // Whether the faces of the current object have normals (None: no face yet).
    let mut object_normals: Option<bool> = None;
    for (idx, line) in lines(text).enumerate() {
        let err = |msg: String| SceneError::parse(file, idx + 1, msg);
        let Some(kw) = line.split_whitespace().next() else {
            continue;
        };
        match kw {
            "v" | "vn" | "vt" | "f" => {
                let (content, commented) = strip_comment(line);
                check.needs_sanitize |= commented;
                let mut toks = content.split_whitespace();
                toks.next();
                match kw {
                    "v" => {
                        let (p, n) = numbers::<6>(toks, "vertex").map_err(err)?;
                        match n {
                            0..=2 => {
                                return Err(err(format!("vertex needs 3 coordinates, found {n}")))
                            }
                            3 => {}
                            4 => {
                                if p[3] == 0.0 {
                                    return Err(err("vertex weight w is zero".into()));
                                }
                                if !(p[0] / p[3]).is_finite()
                                    || !(p[1] / p[3]).is_finite()
                                    || !(p[2] / p[3]).is_finite()
                                {
                                    return Err(err(
                                        "vertex divided by its weight w is not finite".into(),
                                    ));
                                }
                            }
                            5 => {
                                return Err(err("vertex has 5 numbers (expected 3, 4 or 6)".into()))
                            }
                            _ => check.needs_sanitize = true, // x y z r g b: colours are dropped
                        }
                        nv += 1;
                    }
                    "vn" => {
                        let (_, n) = numbers::<3>(toks, "normal").map_err(err)?;
                        if n != 3 {
                            return Err(err(format!("normal needs 3 numbers, found {n}")));
                        }
                        nvn += 1;
                    }
                    "vt" => {
                        let (_, n) = numbers::<3>(toks, "texture coordinate").map_err(err)?;
                        if n < 2 {
                            return Err(err(format!(
                                "texture coordinate needs 2 or 3 numbers, found {n}"
                            )));
                        }
                        nvt += 1;
                    }
                    _ => {
                        let (mut k, mut with_n) = (0usize, 0usize);
                        for tok in toks {
                            if face_vertex(tok, nv, nvt, nvn).map_err(err)? {
                                with_n += 1;
                            }
                            k += 1;
                        }
                        if k < 3 {
                            return Err(err(format!("face needs at least 3 vertices, found {k}")));
                        }
                        if with_n != 0 && with_n != k {
                            return Err(err("face mixes vertices with and without normals".into()));
                        }
                        let has_n = with_n == k;
                        if object_normals == Some(!has_n) {
                            check.splits.push(idx);
                            check.needs_sanitize = true;
                        }
                        object_normals = Some(has_n);
                        check.triangles += k - 2;
                    }
                }
            }
            "l" => check.needs_sanitize = true,
            "o" | "g" => object_normals = None,
            "usemtl" | "mtllib" => {
                let name = line.trim_start()[kw.len()..].trim();
                if name.is_empty() {
                    return Err(err(format!("{kw} needs a name")));
                }
                if !line.starts_with(&format!("{kw} ")) || line[kw.len() + 1..] != *name {
                    check.needs_sanitize = true;
                }
                if kw == "mtllib" {
                    check.mtllibs.push((idx + 1, name.to_string()));
                }
            }
            _ => {} // comments, s, p, curves and unknown statements: ignored (tobj ignores them too)
        }
    }
    Ok(check)
}

/// Rewrite the text as `check_obj` asked (see the module comment). Line numbers shift only
/// where a group line is repeated; tobj no longer reports errors by then.
pub(crate) fn sanitize(text: &str, check: &ObjCheck) -> String {
    let mut out = String::with_capacity(text.len() + 32 * check.splits.len());
    let mut group = String::from("g unnamed_object");
    let mut splits = check.splits.iter().copied().peekable();
    for (idx, line) in lines(text).enumerate() {
        if splits.peek() == Some(&idx) {
            splits.next();
            out.push_str(&group);
            out.push('\n');
        }
        let kw = line.split_whitespace().next().unwrap_or("");
        match kw {
            "o" | "g" => {
                group = line.to_string();
                out.push_str(line);
            }
            "l" => {}
            "v" => {
                // Six numbers are x y z r g b: keep x y z only.
                let content = strip_comment(line).0;
                let n = content.split_whitespace().count();
                let keep = if n == 7 { 4 } else { n };
                for (i, tok) in content.split_whitespace().take(keep).enumerate() {
                    if i > 0 {
                        out.push(' ');
                    }
                    out.push_str(tok);
                }
            }
            "vn" | "vt" | "f" => out.push_str(strip_comment(line).0),
            "usemtl" | "mtllib" => {
                out.push_str(kw);
                out.push(' ');
                out.push_str(line.trim_start()[kw.len()..].trim());
            }
            _ => out.push_str(line),
        }
        out.push('\n');
    }
    out
}
