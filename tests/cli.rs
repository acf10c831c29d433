//! The CLI's output names and help texts: every image flag writes the format its name asks for
//! or refuses the name before anything renders, and the help lists what the code accepts.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use rayflow::image_io::{check_exr_path, read_exr, write_exr, write_ldr, LdrFormat, RgbImage};

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rayflow-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn rayflow(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rayflow"))
        .args(args)
        .output()
        .expect("run rayflow")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A tiny render of the Cornell box with the given output flags.
fn render(extra: &[&str]) -> Output {
    let mut a = vec![
        "render", "cornell", "--spp", "1", "--size", "8x8", "--quiet",
    ];
    a.extend_from_slice(extra);
    rayflow(&a)
}

fn expect_refused(o: &Output, needles: &[&str]) {
    let e = stderr(o);
    assert_eq!(
        o.status.code(),
        Some(1),
        "exit {:?}, stderr:\n{e}",
        o.status.code()
    );
    assert!(!e.contains("panicked"), "panicked:\n{e}");
    for n in needles {
        assert!(e.contains(n), "stderr lacks {n:?}:\n{e}");
    }
    assert!(
        !String::from_utf8_lossy(&o.stdout).contains("rendered"),
        "it rendered before refusing the name"
    );
}

const PNG_MAGIC: &[u8] = b"\x89PNG\r\n\x1a\n";
const JPEG_MAGIC: &[u8] = &[0xFF, 0xD8, 0xFF];

fn starts_with(path: &Path, magic: &[u8]) -> bool {
    std::fs::read(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .starts_with(magic)
}

#[test]
fn dash_o_writes_the_format_its_extension_names() {
    let d = tmp_dir("formats");
    for (name, magic) in [
        ("a.png", PNG_MAGIC),
        ("b.jpg", JPEG_MAGIC),
        ("c.JPEG", JPEG_MAGIC),
    ] {
        let p = d.join(name);
        let o = render(&["-o", p.to_str().unwrap()]);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        assert!(starts_with(&p, magic), "{name} holds the wrong format");
    }
    // A JPEG decodes to the image's size.
    let jpg = image::open(d.join("b.jpg")).expect("decode the JPEG");
    assert_eq!((jpg.width(), jpg.height()), (8, 8));
}

#[test]
fn exr_flag_writes_an_exr() {
    let d = tmp_dir("exr");
    let p = d.join("x.EXR");
    let o = render(&["--exr", p.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let img = read_exr(&p).unwrap();
    assert_eq!((img.width, img.height), (8, 8));
}

#[test]
fn a_wrong_extension_is_refused_before_rendering_naming_flag_and_path() {
    let d = tmp_dir("wrong");
    let png_as_exr = d.join("out.png");
    let o = render(&["--exr", png_as_exr.to_str().unwrap()]);
    expect_refused(&o, &["--exr", "out.png", ".exr"]);
    assert!(!png_as_exr.exists(), "an EXR was written under a .png name");

    for name in ["out.bmp", "out", "out.exr"] {
        let p = d.join(name);
        let o = render(&["-o", p.to_str().unwrap()]);
        expect_refused(&o, &["-o/--output", name, ".png"]);
        assert!(!p.exists(), "{name} was written");
    }

    let adaptive = ["--set", "adaptive.enabled=true"];
    let p = d.join("spp.exr");
    let mut a = adaptive.to_vec();
    a.extend(["--sample-map", p.to_str().unwrap()]);
    expect_refused(&render(&a), &["--sample-map", "spp.exr"]);

    let p = d.join("records.tga");
    let o = render(&[
        "--integrator",
        "direct+cache",
        "--cache-records",
        p.to_str().unwrap(),
    ]);
    expect_refused(&o, &["--cache-records", "records.tga"]);
}

#[test]
fn the_names_are_checked_before_the_scene_is_read() {
    let d = tmp_dir("order");
    let o = rayflow(&[
        "render",
        d.join("no_such_scene.toml").to_str().unwrap(),
        "--exr",
        d.join("x.png").to_str().unwrap(),
    ]);
    expect_refused(&o, &["--exr", "x.png"]);
    assert!(!stderr(&o).contains("no_such_scene"), "{}", stderr(&o));
}

#[test]
fn compare_and_reference_check_their_names() {
    let d = tmp_dir("compare");
    let a = d.join("a.exr");
    let img = RgbImage::from_fn(4, 4, |x, y| [x as f32 * 0.1, y as f32 * 0.1, 0.5]);
    write_exr(&a, &img).unwrap();
    let heat = d.join("heat.exr");
    let o = rayflow(&[
        "compare",
        a.to_str().unwrap(),
        a.to_str().unwrap(),
        "--heatmap",
        heat.to_str().unwrap(),
    ]);
    expect_refused(&o, &["--heatmap", "heat.exr"]);
    assert!(!heat.exists());

    let out = d.join("ref.png");
    let o = rayflow(&[
        "reference",
        "cornell",
        "--spp",
        "1",
        "--size",
        "4x4",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    expect_refused(&o, &["--out", "ref.png", ".exr"]);
    assert!(!out.exists());
}

#[test]
fn the_writers_follow_the_name() {
    let d = tmp_dir("writers");
    let img = RgbImage::from_fn(5, 3, |x, _| [x as f32 * 0.2; 3]);
    assert_eq!(
        LdrFormat::from_path(Path::new("a.PNG")).unwrap(),
        LdrFormat::Png
    );
    assert_eq!(
        LdrFormat::from_path(Path::new("a.jpeg")).unwrap(),
        LdrFormat::Jpeg
    );
    for bad in ["a.exr", "a", "a.png.gz"] {
        let e = LdrFormat::from_path(Path::new(bad))
            .unwrap_err()
            .to_string();
        assert!(e.contains(bad) && e.contains(".png"), "{bad}: {e}");
    }
    assert!(check_exr_path(Path::new("a.exr")).is_ok());
    let e = check_exr_path(Path::new("a.png")).unwrap_err().to_string();
    assert!(e.contains("a.png") && e.contains(".exr"), "{e}");

    write_ldr(&d.join("w.jpg"), &img, 0.0).unwrap();
    assert!(starts_with(&d.join("w.jpg"), JPEG_MAGIC));
    write_ldr(&d.join("w.png"), &img, 0.0).unwrap();
    assert!(starts_with(&d.join("w.png"), PNG_MAGIC));
    assert!(write_exr(&d.join("w.png.tmp"), &img).is_err());
    assert!(!d.join("w.png.tmp").exists());
}

#[test]
fn help_lists_every_integrator_and_accel_the_code_accepts() {
    let o = rayflow(&["render", "--help"]);
    assert!(o.status.success());
    let help = String::from_utf8_lossy(&o.stdout);
    // The names a flag's help lists: "Shorthand for --set KEY=NAME (a, b, c)", on the flag's
    // line or, in clap's long layout, on the lines below it up to the next flag.
    let listed = |flag: &str| -> Vec<String> {
        let lines: Vec<&str> = help.lines().collect();
        let at = lines
            .iter()
            .position(|l| l.trim_start().starts_with(flag))
            .unwrap_or_else(|| panic!("no {flag} in:\n{help}"));
        let text = std::iter::once(lines[at])
            .chain(
                lines[at + 1..]
                    .iter()
                    .copied()
                    .take_while(|l| !l.trim_start().starts_with('-')),
            )
            .collect::<Vec<_>>()
            .join(" ");
        let inner = text
            .split_once("NAME (")
            .and_then(|(_, r)| r.split_once(')'))
            .unwrap_or_else(|| panic!("{flag}: no (list) in {text:?}"))
            .0;
        inner.split(", ").map(str::to_string).collect()
    };
    let integrators = listed("--integrator");
    let mut known: Vec<String> = rayflow::config::Integrator::ALL
        .iter()
        .map(|s| s.name().to_string())
        .collect();
    let mut shown = integrators.clone();
    known.sort();
    shown.sort();
    assert_eq!(shown, known, "--integrator's help");
    let mut accels = listed("--accel");
    let mut known: Vec<String> = rayflow::config::Accel::ALL
        .iter()
        .map(|k| k.name().to_string())
        .collect();
    accels.sort();
    known.sort();
    assert_eq!(accels, known, "--accel's help");
    for word in ["issue", "session"] {
        assert!(
            !help.contains(word),
            "render --help speaks of '{word}':\n{help}"
        );
    }
}
