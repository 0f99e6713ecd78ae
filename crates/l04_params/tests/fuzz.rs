//! Corrupted params files, seeded and bounded: bytes flipped, spans overwritten, files cut,
//! in each of the files `Params::load` reads and in policy.yaml. Every case loads or is
//! refused with an error naming the file — never a panic.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use l04_math::{Corruption, SeededRng};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params")
}

#[test]
fn corrupted_params_files_load_or_are_refused_naming_the_file_never_a_panic() {
    let mut rng = SeededRng::new(5);
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("params");
    let (mut refused, mut loaded, mut failures) = (0, 0, Vec::new());
    for file in ["robot.yaml", "gait.yaml", "hardware.yaml", "policy.yaml"] {
        let original = std::fs::read(root().join(file)).unwrap();
        for case in 0..60 {
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            for entry in std::fs::read_dir(root()).unwrap() {
                let path = entry.unwrap().path();
                if path.is_file() {
                    std::fs::copy(&path, dir.join(path.file_name().unwrap())).unwrap();
                }
            }
            let mut bad = original.clone();
            let kind = Corruption::ALL[rng.index(3)];
            rng.corrupt(&mut bad, kind, if kind == Corruption::Flips { 4 } else { 24 });
            std::fs::write(dir.join(file), bad).unwrap();
            let outcome = catch_unwind(AssertUnwindSafe(|| l04_params::Params::load(&dir).and_then(|p| l04_params::load_policy(&dir, &p.robot).map(|_| ()))));
            match outcome {
                Err(_) => failures.push(format!("{file} case {case}: the loader panicked")),
                Ok(Ok(())) => loaded += 1,
                Ok(Err(e)) => {
                    refused += 1;
                    let message = e.to_string();
                    // A corrupted robot.yaml can also fail policy.yaml's checks (its default pose).
                    let named = message.contains(file) || (file == "robot.yaml" && message.contains("policy.yaml"));
                    if !named {
                        failures.push(format!("{file} case {case}: refused without naming the file: {message}"));
                    }
                }
            }
        }
    }
    println!("240 corrupted params files: {refused} refused, {loaded} loaded (a flipped digit is still a number)");
    assert!(refused > 0, "nothing refused: the corruption did not reach the loader");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
