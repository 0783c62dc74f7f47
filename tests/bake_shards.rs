//! A bake cut over machines, end to end through the binary: three `slfvk bake --shard I/3`
//! processes running at once, `slfvk merge` of their files, and the result byte-identical to
//! one `slfvk bake`; a shard of other settings or a missing shard is refused by name.

mod common;

use common::TempDir;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Small enough for a debug build, yet every shape has several tiles and the spheres
/// (16×8 directions) cost far more per row than the walls.
const PLAN: &[&str] = &["--quality", "draft", "--x", "12", "--y", "12", "--spp", "2"];

fn slfvk(args: &[&str], extra: &[&str]) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_slfvk"));
    command.args(args).args(extra);
    command
}

fn text(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
}

fn run(mut command: Command) -> String {
    let out = command.output().expect("run slfvk");
    let text = text(&out);
    assert!(out.status.success(), "{command:?} failed:\n{text}");
    text
}

fn fail(mut command: Command) -> String {
    let out = command.output().expect("run slfvk");
    let text = text(&out);
    assert_eq!(out.status.code(), Some(1), "{command:?}:\n{text}");
    text
}

fn path(p: &Path) -> &str {
    p.to_str().expect("UTF-8 temp path")
}

#[test]
fn three_shard_processes_merge_into_the_single_machine_bake() {
    let dir = TempDir::new("shards");
    let whole = dir.file("whole.slfraw");
    run(slfvk(&["bake", "-o", path(&whole)], PLAN));

    let parts: Vec<PathBuf> = (0..3)
        .map(|i| dir.file(&format!("part{i}.slfraw")))
        .collect();
    let children: Vec<_> = parts
        .iter()
        .enumerate()
        .map(|(i, part)| {
            let shard = format!("{i}/3");
            slfvk(&["bake", "--shard", &shard, "-o", path(part)], PLAN)
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .expect("spawn shard")
        })
        .collect();
    for (i, child) in children.into_iter().enumerate() {
        let out = child.wait_with_output().expect("wait for shard");
        assert!(out.status.success(), "shard {i}/3:\n{}", text(&out));
        assert!(text(&out).contains(&format!("wrote shard {i}/3")));
    }
    // Every shard holds rows of every expensive shape, and none holds them all.
    for part in &parts {
        let info = run(slfvk(&["info", path(part)], &[]));
        let sphere = info
            .lines()
            .find(|l| l.contains("blue_sphere"))
            .expect("sphere listed");
        assert!(
            !sphere.contains(" 0 of its") && !sphere.contains("144 of its"),
            "{info}"
        );
    }

    let merged = dir.file("merged.slfraw");
    let mut args: Vec<&str> = vec!["merge", "-o", path(&merged)];
    args.extend(parts.iter().rev().map(|p| path(p)));
    let report = run(slfvk(&args, &[]));
    assert!(report.contains("merged 3 shards"), "{report}");
    assert!(
        std::fs::read(&merged).unwrap() == std::fs::read(&whole).unwrap(),
        "the merged bake differs from the single-machine bake"
    );

    // A shard is not a bake anything else reads.
    let info = run(slfvk(&["info", path(&merged)], &[]));
    assert!(info.contains(": raw bake,"), "{info}");
    let out = dir.file("x.slf");
    let refused = fail(slfvk(&["compress", path(&parts[0]), "-o", path(&out)], &[]));
    assert!(refused.contains("slfvk merge"), "{refused}");

    // A shard of other settings, and a missing shard, are refused naming the files.
    let other = dir.file("other2.slfraw");
    run(slfvk(
        &["bake", "--shard", "2/3", "-o", path(&other)],
        &["--quality", "draft", "--x", "12", "--y", "12", "--spp", "3"],
    ));
    let target = dir.file("bad.slfraw");
    let refused = fail(slfvk(
        &[
            "merge",
            "-o",
            path(&target),
            path(&parts[0]),
            path(&parts[1]),
            path(&other),
        ],
        &[],
    ));
    assert!(
        refused.contains("different settings") && refused.contains("other2.slfraw"),
        "{refused}"
    );
    let refused = fail(slfvk(
        &[
            "merge",
            "-o",
            path(&target),
            path(&parts[0]),
            path(&parts[2]),
        ],
        &[],
    ));
    assert!(refused.contains("shard 1/3 is missing"), "{refused}");
    assert!(!target.exists());
    let refused = fail(slfvk(
        &["bake", "--shard", "3/3", "-o", path(&target)],
        PLAN,
    ));
    assert!(refused.contains("--shard 3/3"), "{refused}");
}
