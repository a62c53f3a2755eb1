//! The pictures of README.md and docs/: every picture a page shows exists as a PNG of a
//! sensible size, and `scripts/pictures.sh` (which renders them in the real Rerun
//! viewer) makes one for the default run and one for each shipped scenario. The script
//! needs the viewer and a software renderer, so the test checks its syntax and what it
//! is to produce, not a run of it.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The targets of `](….png)` links in `text`.
fn png_links(text: &str) -> Vec<&str> {
    text.match_indices("](")
        .filter_map(|(i, _)| {
            let rest = &text[i + 2..];
            let end = rest.find(')')?;
            let target = &rest[..end];
            target.ends_with(".png").then_some(target)
        })
        .collect()
}

#[test]
fn every_picture_shown_exists_as_a_small_png() {
    let root = root();
    let mut pages = vec![root.join("README.md")];
    for entry in std::fs::read_dir(root.join("docs")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "md") {
            pages.push(path);
        }
    }
    let mut shown = 0;
    for page in &pages {
        let text = std::fs::read_to_string(page).unwrap();
        for link in png_links(&text) {
            let file = page.parent().unwrap().join(link);
            let bytes = std::fs::read(&file).unwrap_or_else(|e| panic!("{}: {link}: {e}", page.display()));
            assert!(
                bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
                "{} is not a PNG",
                file.display()
            );
            assert!(bytes.len() < 500_000, "{}: {} bytes", file.display(), bytes.len());
            shown += 1;
        }
    }
    assert!(shown >= 8, "README and docs show {shown} pictures");
}

#[test]
fn the_script_makes_the_default_run_and_every_shipped_scenario() {
    let root = root();
    let script = root.join("scripts/pictures.sh");
    let out = std::process::Command::new("bash")
        .arg("-n")
        .arg(&script)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&script).unwrap();
    assert!(
        text.contains("default-run.png") && text.contains("scenarios/*.toml"),
        "{text}"
    );
    for entry in std::fs::read_dir(root.join("scenarios")).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        let picture = root.join("docs/pictures").join(format!("{name}.png"));
        assert!(picture.exists(), "no picture of {name}: run scripts/pictures.sh");
    }
    assert!(root.join("docs/pictures/default-run.png").exists());
}
