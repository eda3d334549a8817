//! `assur check` as CI runs it: `--jobs`, `--shard`, `--junit`, `--report`, and its bad flags.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use common::{assur, crate_path};

/// A fresh temporary folder for one test.
fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("assur-check-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn text(out: &std::process::Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// One test case of a JUnit file: its folder, its failure or error message, its properties.
#[derive(Debug, PartialEq)]
struct Case {
    suite: String,
    failure: Option<String>,
    error: Option<String>,
    properties: BTreeMap<String, String>,
}

/// The test cases of a JUnit file by name, parsed by an XML parser.
fn junit_cases(path: &Path) -> BTreeMap<String, Case> {
    let xml = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&xml).unwrap_or_else(|e| panic!("{e}\n{xml}"));
    assert_eq!(doc.root_element().tag_name().name(), "testsuites");
    let mut cases = BTreeMap::new();
    for suite in doc
        .root_element()
        .children()
        .filter(|n| n.has_tag_name("testsuite"))
    {
        let declared: usize = suite.attribute("tests").unwrap().parse().unwrap();
        let mut count = 0;
        for c in suite.children().filter(|n| n.has_tag_name("testcase")) {
            count += 1;
            let child = |tag: &str| {
                c.children()
                    .find(|n| n.has_tag_name(tag))
                    .map(|n| n.attribute("message").unwrap_or_default().to_string())
            };
            let properties = c
                .children()
                .filter(|n| n.has_tag_name("properties"))
                .flat_map(|p| p.children().filter(|n| n.has_tag_name("property")))
                .map(|p| {
                    (
                        p.attribute("name").unwrap().into(),
                        p.attribute("value").unwrap().into(),
                    )
                })
                .collect();
            let name = c.attribute("name").unwrap().to_string();
            assert!(c.attribute("time").is_some(), "{name} has no time");
            let case = Case {
                suite: suite.attribute("name").unwrap().into(),
                failure: child("failure"),
                error: child("error"),
                properties,
            };
            assert!(cases.insert(name.clone(), case).is_none(), "{name} twice");
        }
        assert_eq!(count, declared, "tests= of {:?}", suite.attribute("name"));
    }
    cases
}

/// The scene files of the crate's `scenes/`, by stem.
fn shipped() -> BTreeSet<String> {
    std::fs::read_dir(crate_path("scenes"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect()
}

#[test]
fn jobs_two_equals_jobs_one_and_the_shards_cover_the_suite_once() {
    let dir = temp("jobs");
    let run = |extra: &[&str], file: &str| {
        let junit = dir.join(file);
        let mut args = vec!["check", "scenes", "--junit", junit.to_str().unwrap()];
        args.extend_from_slice(extra);
        let out = assur(&args);
        let (stdout, stderr) = text(&out);
        // No progress bar when stderr is not a terminal.
        assert!(stderr.is_empty(), "{stderr}");
        (out.status.code(), stdout, junit_cases(&junit))
    };
    let (code1, table1, cases1) = run(&["--jobs", "1"], "one.xml");
    let (code2, table2, cases2) = run(&["--jobs", "2"], "two.xml");
    assert_eq!(code1, Some(0), "{table1}");
    assert_eq!(code1, code2);
    assert_eq!(table1, table2, "the table differs between --jobs 1 and --jobs 2");
    // Every summary figure of the JUnit properties, and every failure, equal.
    assert_eq!(cases1, cases2);
    assert_eq!(cases1.keys().cloned().collect::<BTreeSet<_>>(), shipped());
    assert!(cases1["p6r_plane"].properties.contains_key("min_clearance"));

    let mut seen = BTreeMap::new();
    for k in 1..=3 {
        let shard = format!("{k}/3");
        let (code, table, cases) = run(&["--shard", &shard], &format!("shard{k}.xml"));
        assert_eq!(code, Some(0), "{table}");
        assert!(
            table.contains(&format!("(shard {shard} of {} scenes)", shipped().len())),
            "{table}"
        );
        assert!(!cases.is_empty(), "shard {shard} is empty");
        for (name, case) in cases {
            // The same figures as in the unsharded run.
            assert_eq!(case, cases1[&name], "{name} in shard {shard}");
            assert!(seen.insert(name.clone(), k).is_none(), "{name} in two shards");
        }
    }
    assert_eq!(seen.keys().cloned().collect::<BTreeSet<_>>(), shipped());
}

/// Two folders: `a/` with a passing scene and one whose expectation cannot hold, `b/` with a
/// passing scene and a scene that does not load.
fn mixed_suite(name: &str) -> (PathBuf, PathBuf) {
    let root = temp(name);
    let (a, b) = (root.join("a"), root.join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let urdf = format!("\"{}/", crate_path("urdf").display());
    let copy = |scene: &str, to: &Path, edit: &dyn Fn(String) -> String| {
        let text = std::fs::read_to_string(crate_path(&format!("scenes/{scene}.toml"))).unwrap();
        std::fs::write(to, edit(text.replace("\"../urdf/", &urdf))).unwrap();
    };
    copy("p6r_plane", &a.join("plane.toml"), &|t| t);
    copy("p6r_box", &a.join("too_strict.toml"), &|t| {
        let e = t.replace("min_clearance = 0.05\n", "min_clearance = 0.5\n");
        assert_ne!(e, t, "the edit must apply");
        e
    });
    copy("ur5_ball", &b.join("ur5.toml"), &|t| t);
    std::fs::write(b.join("broken.toml"), "name = \"broken\"\n[robot]\n").unwrap();
    (a, b)
}

/// `assur check a b` of [`mixed_suite`] `name`, writing `file` (beside the two folders) with
/// `flag`, plus `extra` flags: the two folders, the file and the run, which exits 2 (one
/// scene does not load).
fn check_mixed(
    name: &str,
    flag: &str,
    file: &str,
    extra: &[&str],
) -> (PathBuf, PathBuf, PathBuf, std::process::Output) {
    let (a, b) = mixed_suite(name);
    let written = a.parent().unwrap().join(file);
    let mut args = vec![
        "check",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        flag,
        written.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let out = assur(&args);
    assert_eq!(out.status.code(), Some(2), "{:?}", text(&out));
    (a, b, written, out)
}

#[test]
fn junit_has_a_failure_where_check_reports_one_and_an_error_for_a_scene_that_does_not_load() {
    let (a, b, junit, out) = check_mixed("junit", "--junit", "report.xml", &[]);
    let (table, _) = text(&out);
    let cases = junit_cases(&junit);
    assert_eq!(cases.len(), 4, "{cases:?}");
    // Failures exactly on the rows the table marks FAIL.
    for (name, case) in &cases {
        let row = table
            .lines()
            .find(|l| l.starts_with(&format!("| {name} ")))
            .unwrap_or_else(|| panic!("no row for {name} in\n{table}"));
        assert_eq!(case.failure.is_some(), row.contains("FAIL"), "{name}: {row}");
        assert_eq!(case.error.is_some(), row.contains("error:"), "{name}: {row}");
    }
    let strict = &cases["too_strict"];
    assert_eq!(strict.suite, a.display().to_string());
    let failure = strict.failure.as_deref().unwrap();
    assert!(
        failure.contains("min_clearance: expected ≥ 0.5") && failure.contains("measured 0.05"),
        "{failure}"
    );
    assert!(cases["plane"].failure.is_none() && cases["plane"].error.is_none());
    let broken = &cases["broken"];
    assert_eq!(broken.suite, b.display().to_string());
    assert!(
        broken.error.as_deref().unwrap().contains("broken.toml"),
        "{broken:?}"
    );
    assert!(broken.properties.is_empty());
    assert_eq!(cases["ur5"].properties["status"], "completed");
}

#[test]
fn the_report_has_a_row_per_scene_and_a_plot_per_run_failing_first() {
    let (_, _, page, _) = check_mixed("report", "--report", "report.html", &["--jobs", "2"]);
    let html = std::fs::read_to_string(&page).unwrap();
    let doc = scraper::Html::parse_document(&html);
    assert!(doc.errors.is_empty(), "{:?}", doc.errors);
    let sel = |s: &str| scraper::Selector::parse(s).unwrap();
    let rows: Vec<_> = doc.select(&sel("#scenes tbody tr")).collect();
    let names: Vec<String> = rows
        .iter()
        .map(|r| r.select(&sel("td a")).next().unwrap().text().collect())
        .collect();
    let verdicts: Vec<String> = rows
        .iter()
        .map(|r| r.select(&sel("td")).nth(2).unwrap().text().collect())
        .collect();
    assert_eq!(names, ["broken", "too_strict", "plane", "ur5"]);
    assert_eq!(verdicts, ["ERROR", "FAIL", "PASS", "PASS"]);
    // One plot per scene that ran, in its own section, each with the three lines of a run
    // near an obstacle: the clearance, the safety distance and the errors.
    let sections: Vec<_> = doc.select(&sel("section")).collect();
    assert_eq!(sections.len(), 4);
    for s in &sections {
        let id = s.value().attr("id").unwrap();
        assert!(html.contains(&format!("href=\"#{id}\"")), "no link to {id}");
        let plots = s.select(&sel("svg")).count();
        let ran = !s
            .value()
            .has_class("error", scraper::CaseSensitivity::CaseSensitive);
        assert_eq!(plots, usize::from(ran), "{id}");
        if ran {
            let svg = s.select(&sel("svg")).next().unwrap();
            assert!(svg.select(&sel("polyline")).count() >= 4, "{id}");
            assert!(svg.html().contains("#1F77B4"), "{id}: no clearance line");
            assert!(svg.html().contains("#D62728"), "{id}: no safety line");
        }
    }
    // Self-contained: nothing fetched from anywhere.
    for needle in ["http://", "https://", "<link", " src="] {
        let outside = html.replace("http://www.w3.org/2000/svg", "");
        assert!(!outside.contains(needle), "the page refers to {needle}");
    }
}

/// Chromium, if this machine has it.
fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("ASSUR_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .flat_map(|d| ["chromium", "chromium-browser", "google-chrome"].map(|n| d.join(n)))
        .find(|p| p.is_file())
}

#[test]
fn the_report_renders_in_a_headless_browser() {
    let Some(browser) = chromium() else {
        match std::env::var("ASSUR_NO_BROWSER") {
            Ok(why) => {
                eprintln!("SKIPPED: no chromium on this machine ({why})");
                return;
            }
            Err(_) => panic!(
                "no chromium on PATH: install Debian's `chromium` (.ci/run does), point \
                 ASSUR_CHROMIUM at one, or set ASSUR_NO_BROWSER=<why> to skip"
            ),
        }
    };
    let (_, _, page, _) = check_mixed("browser", "--report", "report.html", &[]);
    let root = page.parent().unwrap().to_path_buf();
    let shot = root.join("shot.png");
    let status = std::process::Command::new(&browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--window-size=1200,1800",
            &format!("--user-data-dir={}", root.join("profile").display()),
            &format!("--screenshot={}", shot.display()),
        ])
        .arg(format!("file://{}", page.display()))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .expect("chromium starts");
    assert!(status.success(), "{browser:?} failed: {status}");
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let pixels: Vec<&[u8]> = buf[..info.buffer_size()].chunks(channels).collect();
    let near = |p: &[u8], c: [u8; 3]| p.iter().zip(c).all(|(a, b)| a.abs_diff(b) < 24);
    let white = pixels.iter().filter(|p| near(p, [255, 255, 255])).count();
    let green = pixels.iter().filter(|p| near(p, [204, 255, 204])).count();
    let inked = pixels.len() - white;
    assert!(
        inked * 50 > pixels.len(),
        "the screenshot is blank: {inked} of {} pixels not white",
        pixels.len()
    );
    // The PASS cells' green: the table was laid out and styled.
    assert!(green > 100, "no PASS cell drawn ({green} pixels)");
}

#[test]
fn bad_flags_exit_2_with_one_line_before_any_scene_runs() {
    let dir = temp("bad");
    let missing = dir.join("no/such/folder/x.xml");
    let missing = missing.to_str().unwrap();
    let cases: [(&[&str], &str); 8] = [
        (&["--shard", "0/3"], "--shard 0/3"),
        (&["--shard", "4/3"], "--shard 4/3"),
        (&["--shard", "1/0"], "--shard 1/0"),
        (&["--shard", "two"], "--shard two"),
        (&["--jobs", "0"], "--jobs"),
        (&["--junit", missing], "--junit"),
        (&["--report", missing], "--report"),
        (&["--report", dir.to_str().unwrap()], "--report"),
    ];
    for (flags, named) in cases {
        let mut args = vec!["check", "scenes"];
        args.extend_from_slice(flags);
        let out = assur(&args);
        let (stdout, stderr) = text(&out);
        assert_eq!(out.status.code(), Some(2), "{flags:?}: {stdout}{stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{flags:?}: {stderr}");
        assert!(stderr.contains(named), "{flags:?}: {stderr}");
        // Nothing ran: the table comes after the runs.
        assert!(stdout.is_empty(), "{flags:?} ran scenes: {stdout}");
    }
}
