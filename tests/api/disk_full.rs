//! SQLite on a full disk (issue 28): the database on a small filesystem (a
//! tmpfs of its own, mounted for the test) that a filler file fills up.
//! New work is refused with 507 problem+json, never a 500; reads keep
//! working; running jobs are retried (or failed with a reason that says
//! the disk is full); nothing stored is damaged (`PRAGMA integrity_check`
//! is `ok`, every episode completed before reads back identical, also
//! after a restart); and once the filler is deleted the service recovers
//! by itself: the jobs it had accepted complete, with the results of an
//! undisturbed run, and new work is admitted again.
//!
//! Mounting needs root (CI runs as root); elsewhere the test says SKIPPED,
//! unless `CI` is set, where it fails.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde_json::{Value, json};
use sqlx::Connection;

use crate::blips::{finished_through, get_through, outcome};
use crate::helpers::*;

/// A tmpfs of `SIZE` mounted on a temporary directory, unmounted on drop.
struct SmallDisk {
    dir: tempfile::TempDir,
}

const SIZE: &str = "24m";

impl SmallDisk {
    fn mount() -> Option<SmallDisk> {
        let dir = tempfile::tempdir().expect("temporary directory");
        let out = std::process::Command::new("mount")
            .args([
                "-t",
                "tmpfs",
                "-o",
                &format!("size={SIZE}"),
                "culdesac-test",
            ])
            .arg(dir.path())
            .output();
        match out {
            Ok(out) if out.status.success() => Some(SmallDisk { dir }),
            other => {
                let why = match other {
                    Ok(out) => String::from_utf8_lossy(&out.stderr).into_owned(),
                    Err(e) => e.to_string(),
                };
                assert!(
                    std::env::var_os("CI").is_none(),
                    "CI must be able to mount a tmpfs (as root): {why}"
                );
                eprintln!(
                    "\n*** SKIPPED disk_full: cannot mount a tmpfs ({why}); run as root ***\n"
                );
                None
            }
        }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// Writes a file until the filesystem has only `left` bytes free.
    fn fill(&self, left: u64) -> PathBuf {
        let filler = self.path("filler");
        let mut file = std::fs::File::create(&filler).unwrap();
        for size in [1 << 20, 4096, 1] {
            let block = vec![0u8; size];
            while file.write_all(&block).is_ok() {}
        }
        let _ = file.flush();
        let len = file.metadata().unwrap().len();
        file.set_len(len.saturating_sub(left)).unwrap();
        filler
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount")
            .arg("-l")
            .arg(self.dir.path())
            .status();
    }
}

fn limits() -> culdesac::config::Limits {
    culdesac::config::Limits {
        lease: Duration::from_secs(2),
        ..test_limits()
    }
}

async fn integrity(database: &Path) -> String {
    let url = format!("sqlite://{}", database.display());
    let mut conn = sqlx::sqlite::SqliteConnection::connect(&url).await.unwrap();
    let answer: String = sqlx::query_scalar("PRAGMA integrity_check")
        .fetch_one(&mut conn)
        .await
        .unwrap();
    conn.close().await.unwrap();
    answer
}

fn episode(seed: u64) -> Value {
    json!({"scenario_id": "snail", "seed": seed})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_refuses_new_work_with_507_damages_nothing_and_recovers() {
    let Some(disk) = SmallDisk::mount() else {
        return;
    };
    let database = disk.path("culdesac.db");
    let app = spawn_app_on_file(&database, limits()).await;

    // Before: three completed episodes.
    let mut before = Vec::new();
    for seed in 1..=3 {
        let id = app.submit_episode(episode(seed)).await;
        let path = format!("/v1/episodes/{id}");
        before.push((path.clone(), outcome(&app, &path).await));
    }

    // Fill the disk but for 256 KiB, and start a long episode (a million
    // steps in open space, its goal out of reach: megabytes of trajectory)
    // that runs into the full disk mid-run. Its writes are retried; its
    // lease (2 s) runs out while the disk stays full, so it stops without
    // writing and resumes once space is back.
    let filler = disk.fill(256 << 10);
    let long = json!({
        "scenario": {"world": {"obstacles": [{"type": "circle", "center": [-50, -50], "radius": 1}]},
                     "start": {"x": 0, "y": 0, "theta": 0.785}, "goal": {"x": 9999, "y": 9999}},
        "max_steps": 1_000_000
    });
    let long_id = app.submit_episode(long.clone()).await;
    let long_path = format!("/v1/episodes/{long_id}");
    // Then submit until refused: each answer is 202 or a 507 problem,
    // never a 500.
    let mut accepted = Vec::new();
    let mut refused = None;
    for seed in 10..200 {
        let response = app.post_json("/v1/episodes", &episode(seed)).await;
        match response.status().as_u16() {
            202 => {
                let id = response.json::<Value>().await.unwrap()["id"].clone();
                accepted.push((seed, format!("/v1/episodes/{}", id.as_str().unwrap())));
            }
            507 => {
                refused = Some(assert_problem(response, 507).await);
                break;
            }
            other => panic!(
                "a submission on a full disk answered {other}: {}",
                response.text().await.unwrap()
            ),
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let refused = refused.expect("a full disk refuses new work");
    assert!(
        refused["detail"].as_str().unwrap().contains("disk is full"),
        "{refused}"
    );
    // A scenario too: stored, or 507 (a small row may still fit in a page
    // SQLite has free), never a 500.
    let scenario = app
        .post_json(
            "/v1/scenarios",
            &json!({"name": "full", "world": {"obstacles": []},
                    "start": {"x": 0, "y": 0, "theta": 0}, "goal": {"x": 3, "y": 0}}),
        )
        .await;
    match scenario.status().as_u16() {
        201 => {}
        _ => {
            assert_problem(scenario, 507).await;
        }
    }
    // Reads work, and say what they said before.
    for (path, expected) in &before {
        assert_eq!(
            &outcome(&app, path).await,
            expected,
            "{path} while the disk is full"
        );
    }
    assert_eq!(app.get("/readyz").await.status(), 200);
    tokio::time::sleep(Duration::from_secs(3)).await;
    let stuck = get_through(&app, &long_path).await;
    assert_eq!(
        stuck["status"], "running",
        "the long episode waits for space"
    );

    // Free the space: the service recovers by itself.
    std::fs::remove_file(&filler).unwrap();
    let after = app.submit_episode(episode(300)).await;
    accepted.push((300, format!("/v1/episodes/{after}")));
    let mut finished = Vec::new();
    for (seed, path) in &accepted {
        let job = finished_through(&app, path).await;
        assert!(
            job["status"] == "completed"
                || (job["status"] == "failed"
                    && job["error"].as_str().unwrap_or("").contains("full")),
            "{path}: {} {}",
            job["status"],
            job["error"]
        );
        if job["status"] == "completed" {
            finished.push((*seed, path.clone(), outcome(&app, path).await));
        }
    }
    eprintln!(
        "disk_full: {} submissions accepted on the full disk before the first 507, {} of {} \
         accepted jobs completed after the space was freed",
        accepted.len() - 1,
        finished.len(),
        accepted.len()
    );
    assert!(
        finished.iter().any(|(seed, ..)| *seed == 300),
        "new work runs again once space is freed"
    );
    let long_done = finished_through(&app, &long_path).await;
    assert_eq!(long_done["status"], "completed", "{}", long_done["error"]);
    assert_eq!(long_done["metrics"]["steps"], 1_000_000);
    let long_outcome = outcome(&app, &long_path).await;
    app.stop().await;

    // Nothing damaged: the file checks, and after a restart every episode
    // reads back as it was.
    assert_eq!(integrity(&database).await, "ok");
    let again = spawn_app_on_file(&database, limits()).await;
    for (path, expected) in &before {
        assert_eq!(
            &outcome(&again, path).await,
            expected,
            "{path} after a restart"
        );
    }
    for (_, path, expected) in &finished {
        assert_eq!(
            &outcome(&again, path).await,
            expected,
            "{path} after a restart"
        );
    }
    assert!(outcome(&again, &long_path).await == long_outcome);
    again.stop().await;

    // And the jobs that ran through the fault equal an undisturbed run's.
    let quiet = spawn_app_with(limits()).await;
    for (seed, path, got) in &finished {
        let id = quiet.submit_episode(episode(*seed)).await;
        let expected = outcome(&quiet, &format!("/v1/episodes/{id}")).await;
        for (field, value) in expected.as_object().unwrap() {
            assert!(
                got[field] == *value,
                "{path}: {field} differs from the undisturbed run's"
            );
        }
    }
    let id = quiet.submit_episode(long).await;
    let expected = outcome(&quiet, &format!("/v1/episodes/{id}")).await;
    assert!(
        long_outcome == expected,
        "the long episode differs from the undisturbed run's"
    );
    quiet.stop().await;
}
