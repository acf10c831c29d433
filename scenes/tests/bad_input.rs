//! Bad input gives an error naming the file and the line; nothing panics.
mod common;

use std::path::Path;

use rayflow_scenes::{load_obj, load_obj_str, load_scene};

const TRI: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";

fn obj_err(name: &str, text: &str) -> String {
    let dir = common::temp_dir("bad");
    let p = common::write(&dir, name, text);
    let e = load_obj(&p).expect_err("bad OBJ must not load").to_string();
    let e2 = load_scene(p.to_str().unwrap())
        .expect_err("bad OBJ must not load")
        .to_string();
    assert_eq!(e, e2);
    e
}

fn assert_names(e: &str, file: &str, line: usize) {
    let needle = format!("{file}:{line}:");
    assert!(e.contains(&needle), "expected '{needle}' in: {e}");
}

#[test]
fn truncated_face() {
    let e = obj_err("trunc_face.obj", &format!("{TRI}f 1 2 3\nf 1 2\n"));
    assert_names(&e, "trunc_face.obj", 5);
    assert!(e.contains("at least 3 vertices"), "{e}");
}

#[test]
fn truncated_vertex() {
    let e = obj_err("trunc_v.obj", "v 0 0 0\nv 1.0 2.0\nv 0 1 0\nf 1 2 3\n");
    assert_names(&e, "trunc_v.obj", 2);
    assert!(e.contains("3 coordinates"), "{e}");
}

#[test]
fn file_cut_mid_line() {
    let good = "# cut\nv 0 0 0\nv 1 0 0\nv 0 1.5 0\nf 1 2 3\n";
    let cut = &good[..good.find("1.5").unwrap() + 1]; // "v 0 1"
    let e = obj_err("cut.obj", cut);
    assert_names(&e, "cut.obj", 4);
    // Cut inside a face, after the vertices.
    let e = obj_err("cut2.obj", &good[..good.len() - 3]); // "f 1 2" without newline
    assert_names(&e, "cut2.obj", 5);
}

#[test]
fn face_index_out_of_range() {
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nv 0 0 1\nv 1 0 1\nv 0 1 1\nv 1 1 1\nf 1 2 3\nf 1 2 9\n";
    let e = obj_err("range.obj", text);
    assert_names(&e, "range.obj", 10);
    assert!(e.contains("face index 9 out of range (8 vertices)"), "{e}");
    // Relative indices too, and normals.
    assert_names(
        &obj_err("rel.obj", &format!("{TRI}f -1 -2 -4\n")),
        "rel.obj",
        4,
    );
    assert_names(
        &obj_err("vn.obj", &format!("{TRI}vn 0 0 1\nf 1//1 2//1 3//2\n")),
        "vn.obj",
        5,
    );
    assert_names(
        &obj_err("zero.obj", &format!("{TRI}f 0 1 2\n")),
        "zero.obj",
        4,
    );
}

#[test]
fn nan_and_inf_vertex() {
    let e = obj_err("nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
    assert_names(&e, "nan.obj", 2);
    assert_names(
        &obj_err("inf.obj", "v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n"),
        "inf.obj",
        3,
    );
    assert_names(
        &obj_err("big.obj", "v 0 0 0\nv 1e39 0 0\nv 0 1 0\nf 1 2 3\n"),
        "big.obj",
        2,
    );
    assert_names(
        &obj_err(
            "vn_nan.obj",
            &format!("{TRI}vn 0 NaN 1\nf 1//1 2//1 3//1\n"),
        ),
        "vn_nan.obj",
        4,
    );
}

#[test]
fn mtl_bad_number() {
    let dir = common::temp_dir("badmtl");
    common::write(&dir, "bad.mtl", "# comment\nnewmtl red\nKd 0.5 abc 0.2\n");
    let p = common::write(
        &dir,
        "m.obj",
        format!("mtllib bad.mtl\n{TRI}usemtl red\nf 1 2 3\n"),
    );
    let e = load_obj(&p).unwrap_err().to_string();
    assert_names(&e, "bad.mtl", 3);
    assert!(e.contains("abc"), "{e}");
    // Too few colour numbers (tobj itself would panic here) and a bad illum.
    common::write(&dir, "bad2.mtl", "newmtl red\nKs 0.5 0.5\n");
    let p = common::write(&dir, "m2.obj", format!("mtllib bad2.mtl\n{TRI}f 1 2 3\n"));
    assert_names(&load_obj(&p).unwrap_err().to_string(), "bad2.mtl", 2);
    common::write(&dir, "bad3.mtl", "newmtl red\nKd 1 1 1\nillum two\n");
    let p = common::write(&dir, "m3.obj", format!("mtllib bad3.mtl\n{TRI}f 1 2 3\n"));
    assert_names(&load_obj(&p).unwrap_err().to_string(), "bad3.mtl", 3);
    // A missing library names it and the OBJ line.
    let p = common::write(
        &dir,
        "m4.obj",
        format!("{TRI}mtllib nothere.mtl\nf 1 2 3\n"),
    );
    let e = load_obj(&p).unwrap_err().to_string();
    assert_names(&e, "m4.obj", 4);
    assert!(e.contains("nothere.mtl"), "{e}");
}

#[test]
fn missing_files_name_the_path() {
    for spec in [
        "/nonexistent/rayflow/x.obj",
        "/nonexistent/rayflow/x.obj.gz",
        "/nonexistent/rayflow/scene.toml",
    ] {
        let e = load_scene(spec).unwrap_err().to_string();
        assert!(e.contains(spec), "{spec}: {e}");
    }
    let e = load_obj(Path::new("/nonexistent/rayflow/y.obj"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nonexistent/rayflow/y.obj"), "{e}");
}

#[test]
fn toml_unknown_key() {
    let dir = common::temp_dir("badtoml");
    let p = common::write(
        &dir,
        "unknown.toml",
        "[camera]\neye = [0, 0, 5]\ntarget = [0, 0, 0]\nfov = 40\n",
    );
    let e = load_scene(p.to_str().unwrap()).unwrap_err().to_string();
    assert!(e.contains("unknown.toml:"), "{e}");
    assert!(e.contains("fov"), "{e}");
    assert!(
        e.contains(":4:") || e.contains(":2:") || e.contains(":1:"),
        "{e}"
    );

    let p = common::write(&dir, "unknown2.toml", "[[mesh]]\nbuiltin = \"cornell\"\n\n[[mesh]]\nshape = \"box\"\nmin = [0,0,0]\nmax = [1,1,1]\ncolour = \"red\"\n");
    let e = load_scene(p.to_str().unwrap()).unwrap_err().to_string();
    assert!(e.contains("unknown2.toml:") && e.contains("colour"), "{e}");

    let p = common::write(
        &dir,
        "unknown3.toml",
        "[[mesh]]\nbuiltin = \"cornell\"\n[material.white]\nkd = [1, 1, 1]\nroughness = 0.3\n",
    );
    let e = load_scene(p.to_str().unwrap()).unwrap_err().to_string();
    assert!(
        e.contains("unknown3.toml:") && e.contains("roughness"),
        "{e}"
    );

    let p = common::write(&dir, "syntax.toml", "[camera\neye = [0, 0, 5]\n");
    let e = load_scene(p.to_str().unwrap()).unwrap_err().to_string();
    assert!(e.contains("syntax.toml:1:"), "{e}");
}

#[test]
fn toml_missing_mesh_file() {
    let dir = common::temp_dir("badtoml2");
    let p = common::write(
        &dir,
        "missing.toml",
        "[film]\nwidth = 8\nheight = 8\n\n[[mesh]]\nfile = \"no_such_mesh.obj\"\n",
    );
    let e = load_scene(p.to_str().unwrap()).unwrap_err().to_string();
    assert!(
        e.contains("missing.toml") && e.contains("no_such_mesh.obj"),
        "{e}"
    );
    assert!(e.contains("missing.toml:5:"), "{e}");
    // A bad OBJ named by a TOML: both files named, the OBJ with its line.
    common::write(&dir, "bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
    let p = common::write(&dir, "badmesh.toml", "[[mesh]]\nfile = \"bad.obj\"\n");
    let e = load_scene(p.to_str().unwrap()).unwrap_err().to_string();
    assert!(
        e.contains("badmesh.toml") && e.contains("bad.obj:4:"),
        "{e}"
    );
}

#[test]
fn invalid_utf8_names_the_line() {
    let dir = common::temp_dir("utf8");
    let p = common::write(&dir, "u.obj", b"v 0 0 0\nv 1 0 0\nv 0 \xff 0\n".as_slice());
    let e = load_obj(&p).unwrap_err().to_string();
    assert!(e.contains("u.obj:3:"), "{e}");
}

/// Random bytes and mutated OBJ/MTL/TOML text never panic.
#[test]
fn garbage_never_panics() {
    let mut rng = common::Rng(0x9E37_79B9_7F4A_7C15);
    let obj = include_str!("../data/cornell/scene.obj");
    let mtl = include_str!("../data/cornell/scene.mtl");
    let toml = "[camera]\neye = [278, 273, -800]\ntarget = [278, 273, -799]\nvfov = 39.3\n[film]\nwidth = 16\nheight = 16\n\
                [[mesh]]\nfile = \"scene.obj\"\nscale = 2\n[[mesh]]\nshape = \"sphere\"\nradius = 50\nmaterial = \"g\"\n\
                [material.g]\nks = [0.5, 0.5, 0.5]\nns = 100\n[[light]]\ntype = \"quad\"\ncorner = [0,0,0]\nedge1 = [1,0,0]\nedge2 = [0,0,1]\nradiance = [1,1,1]\n";
    let tokens: &[&[u8]] = &[
        b" ", b"\n", b"/", b"-", b"0", b"9", b"1e40", b"nan", b"#", b"f ", b"v ", b"vn ",
        b"usemtl ", b"mtllib ", b"l 1 2 3", b"\xff", b"=", b"[", b"]", b"\"", b".", b"\r",
    ];
    let mutate = |rng: &mut common::Rng, src: &[u8]| -> Vec<u8> {
        let mut b = src.to_vec();
        for _ in 0..1 + rng.below(6) {
            if b.is_empty() {
                break;
            }
            let at = rng.below(b.len());
            match rng.below(5) {
                0 => b[at] = rng.next() as u8,
                1 => b.truncate(at),
                2 => {
                    let t = tokens[rng.below(tokens.len())];
                    b.splice(at..at, t.iter().copied());
                }
                3 => {
                    let end = (at + rng.below(40)).min(b.len());
                    b.drain(at..end);
                }
                _ => b[at] = b"0123456789 /\n-."[rng.below(15)],
            }
        }
        b
    };
    let dir = common::temp_dir("garbage");
    let (mut ok, mut err) = (0, 0);
    let mut tally = |r: bool| if r { ok += 1 } else { err += 1 };
    for i in 0..300 {
        // Mutated OBJ with a good MTL, in memory and as files.
        let o = mutate(&mut rng, obj.as_bytes());
        if let Ok(text) = std::str::from_utf8(&o) {
            tally(load_obj_str("m.obj", text, &[("scene.mtl", mtl)]).is_ok());
        }
        // Mutated MTL with a good OBJ.
        let m = mutate(&mut rng, mtl.as_bytes());
        if let Ok(text) = std::str::from_utf8(&m) {
            tally(load_obj_str("m.obj", obj, &[("scene.mtl", text)]).is_ok());
        }
        if i % 3 == 0 {
            common::write(&dir, "scene.obj", &o);
            common::write(&dir, "scene.mtl", &m);
            tally(load_scene(dir.join("scene.obj").to_str().unwrap()).is_ok());
            let t = mutate(&mut rng, toml.as_bytes());
            common::write(&dir, "scene.toml", &t);
            tally(load_scene(dir.join("scene.toml").to_str().unwrap()).is_ok());
            tally(load_scene(dir.to_str().unwrap()).is_ok());
        }
        // Pure random bytes, sometimes with a gzip header.
        let n = rng.below(300);
        let mut r: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
        if i % 4 == 0 {
            r.splice(0..0, [0x1f, 0x8b]);
        }
        common::write(&dir, "r.obj", &r);
        tally(load_scene(dir.join("r.obj").to_str().unwrap()).is_ok());
        common::write(&dir, "r.toml", &r);
        tally(load_scene(dir.join("r.toml").to_str().unwrap()).is_ok());
        let spec = String::from_utf8_lossy(&r[..r.len().min(12)]).into_owned();
        let _ = load_scene(&format!("furnace:{spec}"));
    }
    println!("garbage: {ok} loaded, {err} rejected");
    assert!(err > 100 && ok > 10, "{ok} loaded, {err} rejected");
}
