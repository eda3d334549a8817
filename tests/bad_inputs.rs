//! The bad-input corpus (`tests/fixtures/bad/`, issue 10): every file is refused with exit
//! code 2 and one line that names what is wrong — the line each file states in its first
//! line (`# expect: …` or `<!-- expect: … -->`). URDFs go through `assur fk`, scenes through
//! `assur run`; none may panic, hang or print NaN.

mod common;

use common::assur;

fn expected(text: &str) -> String {
    let first = text
        .lines()
        .find(|l| l.contains("expect:"))
        .expect("an expect: line");
    let m = first.split_once("expect:").unwrap().1;
    m.trim().trim_end_matches("-->").trim().to_string()
}

#[test]
fn every_bad_input_is_refused_by_name_in_one_line() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/bad");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let mut checked = 0;
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let want = expected(&text);
        let path = f.to_str().unwrap();
        let out = match f.extension().and_then(|e| e.to_str()) {
            Some("urdf") => assur(&["fk", path, "--q", "0"]),
            Some("toml") => assur(&["run", path, "--quiet"]),
            _ => continue,
        };
        let err = String::from_utf8_lossy(&out.stderr);
        let name = f.file_name().unwrap().to_string_lossy();
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{name}: {err}");
        assert!(err.contains(&want), "{name}: `{}` lacks `{want}`", err.trim());
        assert!(
            !err.contains("panicked") && !err.to_lowercase().contains("nan,"),
            "{name}: {err}"
        );
        checked += 1;
    }
    assert!(checked >= 20, "only {checked} bad inputs");
}

/// An axis of 1e308 is a direction like any other: normalised without overflow.
#[test]
fn a_huge_axis_gives_finite_screws() {
    let out = assur(&["fk", "tests/fixtures/huge_axis.urdf", "--q", "0.1", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        !text.contains("null") && !text.to_lowercase().contains("nan"),
        "{text}"
    );
}

/// A chain of 8,000 fixed links behind one joint loads (the walk is iterative).
#[test]
fn a_long_chain_of_fixed_links_loads() {
    let mut parts = vec![
        r#"<robot name="long"><link name="l0"/><link name="m0"/>"#.to_string(),
        r#"<joint name="j" type="revolute"><parent link="l0"/><child link="m0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#.to_string(),
    ];
    for i in 1..8000 {
        parts.push(format!(
            r#"<link name="m{i}"/><joint name="f{i}" type="fixed"><parent link="m{}"/><child link="m{i}"/><origin xyz="0 0 0.001"/></joint>"#,
            i - 1
        ));
    }
    parts.push("</robot>".into());
    let robot = assur::io::urdf::load_str(&parts.join("\n"), None, &Default::default()).unwrap();
    assert_eq!(robot.links.len(), 8001);
    let k = robot.forward(&[0.1]).unwrap();
    assert!((robot.tip_pose(&k).translation.vector.z - 7.999).abs() < 1e-9);
}

/// A URDF of many megabytes (a hundred thousand links) is refused at once by its size, and
/// one under the size limit with more than 10,000 links by its count, each in one line.
#[test]
fn huge_urdfs_are_refused_by_size_and_by_link_count() {
    let dir = std::env::temp_dir().join(format!("assur-huge-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, links: usize| {
        let mut text = String::from("<robot name=\"big\"><link name=\"base\"/>\n");
        for i in 0..links {
            let parent = if i == 0 {
                "base".to_string()
            } else {
                format!("l{}", i / 2)
            };
            text.push_str(&format!(
                "<link name=\"l{i}\"><visual><geometry><box size=\"0.01 0.01 0.01\"/></geometry></visual></link>\n\
                 <joint name=\"f{i}\" type=\"fixed\"><parent link=\"{parent}\"/><child link=\"l{i}\"/><origin xyz=\"0 0 0.001\"/></joint>\n"
            ));
        }
        text.push_str("</robot>\n");
        let path = dir.join(name);
        std::fs::write(&path, &text).unwrap();
        (path, text.len())
    };
    for (name, links, want) in [
        ("huge.urdf", 100_000, "bytes; a URDF of at most"),
        (
            "many.urdf",
            12_000,
            "<robot> has 12001 links; at most 10000 are read",
        ),
    ] {
        let (path, bytes) = write(name, links);
        let out = assur(&["fk", path.to_str().unwrap(), "--q", "0"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name} ({bytes} bytes): {err}");
        assert_eq!(err.trim().lines().count(), 1, "{name}: {err}");
        assert!(err.contains(want), "{name}: `{}` lacks `{want}`", err.trim());
    }
    std::fs::remove_dir_all(&dir).ok();
}
