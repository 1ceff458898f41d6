//! Multi-file outputs under SIGKILL at every rename: a folder set (a gait library) is all old or
//! all new; a loose set (`simulate --trace --json`, `batch --out`, `batch merge --out`) is all
//! old, all new, or refused by its reader as mixed, through the set's manifest (src/files.rs).

use super::gait_text;
use crate::common::sandbox::{run_bounded, Sandbox};

/// Each file's text, or `None` when absent.
type State = Vec<Option<String>>;

fn snapshot(sb: &Sandbox, files: &[&str]) -> State {
    files
        .iter()
        .map(|f| std::fs::read_to_string(sb.path(f)).ok())
        .collect()
}

fn restore(sb: &Sandbox, files: &[&str], state: &State) {
    for (f, s) in files.iter().zip(state) {
        match s {
            Some(text) => std::fs::write(sb.path(f), text).unwrap(),
            None => {
                let _ = std::fs::remove_file(sb.path(f));
            }
        }
    }
}

/// A writer and the set it writes: `files` (manifests included), the state `old` they start
/// from, and for a loose set the `reader` command that reads a member.
struct Case<'a> {
    run: (&'a [&'a str], i32),
    files: &'a [&'a str],
    old: State,
    reader: Option<&'a [&'a str]>,
}

/// Kills the writer before each of its renames in turn. After every kill each file is old or
/// new; a folder set is all old or all new; a loose set whose members are neither is refused by
/// its reader (exit 2, "mixed output set", the manifest named), and all new is read (exit 0).
fn kill_at_every_rename(sb: &Sandbox, case: &Case) {
    let (args, code) = case.run;
    restore(sb, case.files, &case.old);
    sb.run(args, code);
    let new = snapshot(sb, case.files);
    assert!(
        new.iter()
            .zip(&case.old)
            .all(|(n, o)| n.is_some() && n != o),
        "the run writes every file: {new:?}"
    );
    let read = |expect: i32| case.reader.map(|r| sb.run(r, expect).1);
    read(0);
    let mut mixed_seen = 0;
    for n in 1.. {
        restore(sb, case.files, &case.old);
        let at = n.to_string();
        let (status, _, err) = run_bounded(&sb.work, args, &[("GAITLAB_TEST_KILL_AT_RENAME", &at)]);
        assert!(!err.contains("panicked at"), "{err}");
        let now = snapshot(sb, case.files);
        if status == Some(code) {
            assert_eq!(now, new, "no kill at rename {n}: the run completes");
            break;
        }
        assert_eq!(status, None, "killed at rename {n}");
        let each_whole = now
            .iter()
            .zip(case.old.iter().zip(&new))
            .all(|(x, (o, w))| x == o || x == w);
        assert!(each_whole, "rename {n}: every file old or new");
        // Manifests are renamed in first: members all old may sit beside a new manifest (the
        // reader may refuse them as mixed); members of both runs always do, and are refused.
        let members = |s: &State| -> State {
            let kept = case
                .files
                .iter()
                .zip(s)
                .filter(|(f, _)| !f.ends_with(".set.json"));
            kept.map(|(_, x)| x.clone()).collect()
        };
        let (m_now, m_old, m_new) = (members(&now), members(&case.old), members(&new));
        if m_now != m_old && m_now != m_new {
            mixed_seen += 1;
            let err = read(2).unwrap_or_else(|| panic!("rename {n}: a folder set mixed"));
            assert!(err.contains("mixed output set"), "rename {n}: {err}");
            assert!(err.contains(".set.json"), "the manifest named: {err}");
        } else if m_now == m_new {
            read(0);
        }
        assert!(n < 50, "a bounded number of renames");
    }
    if case.reader.is_some() {
        assert!(mixed_seen > 0, "a loose set has mixed states to detect");
    }
    let leftovers: Vec<_> = std::fs::read_dir(&sb.work)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("gaitlab-tmp"))
        .collect();
    assert!(
        leftovers.is_empty(),
        "a killed run's temporary files are removed: {leftovers:?}"
    );
}

fn strings(v: &[&str]) -> State {
    v.iter().map(|s| Some(s.to_string())).collect()
}

#[test]
fn sigkill_at_every_rename_leaves_whole_or_detected_sets() {
    let sb = Sandbox::new();
    let g = sb.write("g.json", &gait_text());
    // P1 walks its orbit with no violation under the default controller: exit 0.
    let sim = |steps| {
        [
            "simulate",
            &g,
            "--steps",
            steps,
            "--no-stability",
            "--trace",
            "t.csv",
            "--json",
            "s.json",
        ]
        .map(String::from)
    };
    let (sim1, sim2) = (sim("1"), sim("2"));
    let sim1: Vec<&str> = sim1.iter().map(|s| s.as_str()).collect();
    let sim2: Vec<&str> = sim2.iter().map(|s| s.as_str()).collect();
    let files = ["t.csv", "s.json", "t.set.json", "s.set.json"];
    let plot: &[&str] = &["plot", "t.csv", "--gait", &g, "--out", "figs"];
    // From files no gaitlab run wrote (no manifest), then from a whole earlier set.
    let mut old = strings(&["old trace", "old report"]);
    old.extend([None, None]);
    let mut case = Case {
        run: (&sim1, 0),
        files: &files,
        old,
        reader: Some(plot),
    };
    kill_at_every_rename(&sb, &case);
    restore(&sb, &files, &vec![None; 4]);
    sb.run(&sim2, 0);
    case.old = snapshot(&sb, &files);
    kill_at_every_rename(&sb, &case);

    let batch = |steps| ["batch", &g, "--steps", steps, "--no-rho", "--out", "b"];
    let files = ["b.csv", "b.jsonl", "b.set.json"];
    sb.run(&batch("2"), 0);
    std::fs::copy(sb.path("b.jsonl"), sb.path("two.jsonl")).unwrap();
    let merge_b: &[&str] = &["batch", "merge", "b.jsonl", "--out", "r"];
    kill_at_every_rename(
        &sb,
        &Case {
            run: (&batch("1"), 0),
            files: &files,
            old: snapshot(&sb, &files),
            reader: Some(merge_b),
        },
    );
    std::fs::copy(sb.path("b.jsonl"), sb.path("one.jsonl")).unwrap();
    let files = ["m.csv", "m.jsonl", "m.set.json"];
    sb.run(&["batch", "merge", "two.jsonl", "--out", "m"], 0);
    kill_at_every_rename(
        &sb,
        &Case {
            run: (&["batch", "merge", "one.jsonl", "--out", "m"], 0),
            files: &files,
            old: snapshot(&sb, &files),
            reader: Some(&["batch", "merge", "m.jsonl", "--out", "r"]),
        },
    );

    std::fs::create_dir(sb.path("lib")).unwrap();
    let build = [
        "library",
        "build",
        "--init",
        &g,
        "--speeds",
        "0.2:0.2:0.1",
        "--no-stability",
        "--out",
        "lib",
    ];
    kill_at_every_rename(
        &sb,
        &Case {
            run: (&build, 0),
            files: &["lib/index.json", "lib/planar7-v0.20.json"],
            old: strings(&["old index", "old member"]),
            reader: None,
        },
    );
    let lib_left: Vec<_> = std::fs::read_dir(sb.path("lib"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(lib_left.len(), 2, "{lib_left:?}");
}

#[test]
fn a_set_member_changed_alone_is_refused_or_read_as_a_lone_file() {
    let sb = Sandbox::new();
    let g = sb.write("g.json", &gait_text());
    sb.run(&["batch", &g, "--steps", "1", "--no-rho", "--out", "b"], 0);
    // Edited by hand: the manifest no longer matches, the reader says which file.
    let jsonl = std::fs::read_to_string(sb.path("b.jsonl")).unwrap();
    sb.write("b.jsonl", &format!("{jsonl}\n"));
    let (_, err) = sb.run(&["batch", "merge", "b.jsonl", "--out", "r"], 2);
    assert!(
        err.contains("mixed output set") && err.contains("b.jsonl"),
        "{err}"
    );
    // Rewritten alone by gaitlab: the manifest naming it is dropped, the file reads as it is.
    let sim = [
        "simulate",
        &g,
        "--no-stability",
        "--trace",
        "t.csv",
        "--steps",
    ];
    sb.run(&[&sim[..], &["1", "--json", "s.json"]].concat(), 0);
    assert!(sb.path("t.set.json").exists());
    sb.run(&[&sim[..], &["2"]].concat(), 0);
    assert!(!sb.path("t.set.json").exists());
    sb.run(&["plot", "t.csv", "--gait", &g, "--out", "figs"], 0);
    // A file of the user's where a manifest would go is not replaced.
    sb.write("c.set.json", "mine");
    sb.run(&["batch", &g, "--steps", "1", "--no-rho", "--out", "c"], 2);
    assert_eq!(
        std::fs::read_to_string(sb.path("c.set.json")).unwrap(),
        "mine"
    );
    assert!(!sb.path("c.csv").exists());
}
