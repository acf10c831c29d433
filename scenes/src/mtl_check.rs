//! A line validator for MTL text: line-accurate errors, and a normalised copy that tobj
//! loads without surprises (`Kd r` expanded to `Kd r r r`, trailing comments dropped; tobj
//! would panic on a colour with fewer than three numbers).

use crate::obj_check::{lines, number};
use crate::SceneError;

/// Numbers of a statement, trailing `#` comment dropped.
fn numbers(rest: &str, what: &str) -> Result<Vec<f32>, String> {
    let content = rest.split('#').next().unwrap_or("");
    content
        .split_whitespace()
        .map(|t| number(t, what))
        .collect()
}

fn one(rest: &str, what: &str) -> Result<f32, String> {
    let v = numbers(rest, what)?;
    match v.len() {
        1 => Ok(v[0]),
        n => Err(format!("{what} needs 1 number, found {n}")),
    }
}

/// Validate `text` (named `file` in messages); return the normalised text for tobj.
pub(crate) fn check_mtl(file: &str, text: &str) -> Result<String, SceneError> {
    let mut out = String::with_capacity(text.len());
    for (idx, line) in lines(text).enumerate() {
        let err = |msg: String| SceneError::parse(file, idx + 1, msg);
        let line = line.trim();
        let kw = line.split_whitespace().next().unwrap_or("");
        let rest = &line[kw.len()..];
        match kw {
            "" => {}
            _ if kw.starts_with('#') => {}
            "newmtl" => {
                let name = rest.trim();
                if name.is_empty() {
                    return Err(err("newmtl needs a name".into()));
                }
                out.push_str("newmtl ");
                out.push_str(name);
            }
            "Ka" | "Kd" | "Ks" | "Ke" | "Tf" => {
                let v = numbers(rest, kw).map_err(err)?;
                let c = match v.len() {
                    1 => [v[0]; 3],
                    3 => [v[0], v[1], v[2]],
                    n => return Err(err(format!("{kw} needs 3 numbers (or 1), found {n}"))),
                };
                if kw != "Tf" && c.iter().any(|&x| x < 0.0) {
                    return Err(err(format!("{kw} has a negative component")));
                }
                out.push_str(&format!("{kw} {} {} {}", c[0], c[1], c[2]));
            }
            "Ns" | "Ni" | "d" | "Tr" | "sharpness" => {
                let x = one(rest, kw).map_err(err)?;
                if kw == "Ns" && x < 0.0 {
                    return Err(err(format!("Ns {x} is negative")));
                }
                if kw == "Ni" && x <= 0.0 {
                    return Err(err(format!("Ni {x} must be positive")));
                }
                if matches!(kw, "d" | "Tr") && !(0.0..=1.0).contains(&x) {
                    return Err(err(format!("{kw} {x} is outside 0..1")));
                }
                out.push_str(&format!("{kw} {x}"));
            }
            "illum" => {
                let content = rest.split('#').next().unwrap_or("").trim();
                let n: u8 = content.parse().map_err(|_| {
                    err(format!("bad illum '{content}' (expected an integer 0-10)"))
                })?;
                if n > 10 {
                    return Err(err(format!("bad illum {n} (expected 0-10)")));
                }
                out.push_str(&format!("illum {n}"));
            }
            _ if kw.starts_with("map_")
                || matches!(kw, "bump" | "disp" | "decal" | "refl" | "norm") =>
            {
                if rest.trim().is_empty() {
                    return Err(err(format!("{kw} needs a file name")));
                }
                out.push_str(line);
            }
            _ => out.push_str(line), // unknown statements: kept, tobj stores and we ignore them
        }
        out.push('\n');
    }
    Ok(out)
}
