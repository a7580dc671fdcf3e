use super::signals::LIVE_TEMPS;
use super::*;
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("squat-util-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn nothing_is_replaced_unless_every_output_commits() {
    let d = scratch("staging");
    let keep = d.join("keep.csv");
    std::fs::write(&keep, b"old").unwrap();
    {
        let mut st = Staging::new();
        let t = st.file(&keep).unwrap();
        std::fs::write(&t, b"new").unwrap();
        // The second output cannot be reserved: the command fails, the first is kept.
        assert!(st.file(&d.join("no/such/dir/x.json")).is_err());
    }
    assert_eq!(std::fs::read(&keep).unwrap(), b"old");
    assert_eq!(
        std::fs::read_dir(&d).unwrap().count(),
        1,
        "a temporary was left"
    );
    let mut st = Staging::new();
    let a = st.file(&keep).unwrap();
    let frames = st.dir(&d.join("frames")).unwrap();
    std::fs::write(&a, b"new").unwrap();
    std::fs::write(frames.join("f0.png"), b"x").unwrap();
    assert!(st.file(&keep).is_err(), "the same destination twice");
    assert!(!d.join("frames").exists());
    st.commit().unwrap();
    assert_eq!(std::fs::read(&keep).unwrap(), b"new");
    assert!(d.join("frames/f0.png").is_file());
    assert!(
        LIVE_TEMPS
            .lock()
            .unwrap()
            .iter()
            .all(|(p, _)| !p.starts_with(&d))
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn refuses_directories_and_nonempty_frame_folders() {
    let d = scratch("dirs");
    assert!(Staging::new().file(&d).is_err());
    std::fs::write(d.join("x"), b"").unwrap();
    assert!(Staging::new().dir(&d).is_err());
    assert!(Staging::new().dir(&d.join("x")).is_err());
    write_atomic(&d.join("y"), |w| w.write_all(b"yes")).unwrap();
    assert_eq!(std::fs::read(d.join("y")).unwrap(), b"yes");
    let e = write_atomic(&d.join("y"), |_| Err(std::io::Error::other("boom")));
    assert!(e.is_err());
    assert_eq!(std::fs::read(d.join("y")).unwrap(), b"yes");
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 2);
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn outputs_equal_to_an_input_or_to_each_other_are_refused() {
    let d = scratch("same");
    let input = d.join("s.toml");
    std::fs::write(&input, b"in").unwrap();
    let mut st = Staging::new();
    st.input(&input).unwrap();
    st.input(Path::new("no-such-builtin-name")).unwrap();
    let e = st.file(&d.join("./s.toml")).unwrap_err().to_string();
    assert!(e.contains("also an input"), "{e}");
    let a = d.join("a.csv");
    st.file(&a).unwrap();
    let e = st.file(&d.join(".").join("a.csv")).unwrap_err().to_string();
    assert!(e.contains("two outputs"), "{e}");
    assert!(st.file(Path::new("-")).is_ok());
    assert!(st.file(Path::new("-")).is_err(), "standard output twice");
    // An input declared after the output it equals.
    std::fs::write(&a, b"old").unwrap();
    assert!(st.input(&a).is_err());
    drop(st);
    assert_eq!(std::fs::read(&input).unwrap(), b"in");
    assert_eq!(std::fs::read(&a).unwrap(), b"old");
    std::fs::remove_dir_all(&d).unwrap();
}

#[cfg(unix)]
#[test]
fn symlinks_are_followed_and_special_files_written_in_place() {
    let d = scratch("links");
    let target = d.join("real.csv");
    std::fs::write(&target, b"old").unwrap();
    let link = d.join("link.csv");
    std::os::unix::fs::symlink("real.csv", &link).unwrap();
    write_atomic(&link, |w| w.write_all(b"new")).unwrap();
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink(),
        "the link was replaced"
    );
    assert_eq!(std::fs::read(&target).unwrap(), b"new");
    // A dangling link creates the file it names.
    let dangling = d.join("dangling.csv");
    std::os::unix::fs::symlink("made.csv", &dangling).unwrap();
    write_atomic(&dangling, |w| w.write_all(b"made")).unwrap();
    assert_eq!(std::fs::read(d.join("made.csv")).unwrap(), b"made");
    // A device is written in place: /dev/null stays a device, twice over.
    let mut st = Staging::new();
    let t1 = st.file(Path::new("/dev/null")).unwrap();
    let t2 = st.file(Path::new("/dev/null")).unwrap();
    assert!(!t1.starts_with("/dev") && !t2.starts_with("/dev"));
    std::fs::write(&t1, b"x").unwrap();
    st.commit().unwrap();
    use std::os::unix::fs::FileTypeExt;
    assert!(
        std::fs::metadata("/dev/null")
            .unwrap()
            .file_type()
            .is_char_device()
    );
    assert!(!t1.exists() && !t2.exists(), "a temporary was left");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn long_names_get_temporaries_that_fit_and_too_long_ones_are_refused() {
    let d = scratch("long");
    let name = format!("{}.csv", "é".repeat(123)); // 250 bytes
    assert_eq!(name.len(), 250);
    write_atomic(&d.join(&name), |w| w.write_all(b"ok")).unwrap();
    assert_eq!(std::fs::read(d.join(&name)).unwrap(), b"ok");
    let tmp = temp_path(&d.join(&name));
    assert!(tmp.file_name().unwrap().len() <= MAX_NAME_BYTES);
    let e = Staging::new()
        .file(&d.join("x".repeat(256)))
        .unwrap_err()
        .to_string();
    assert!(e.contains("256 bytes"), "{e}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[cfg(unix)]
#[test]
fn inputs_are_read_once_within_their_limit_whatever_they_are() {
    let d = scratch("read");
    let f = d.join("f.txt");
    std::fs::write(&f, b"12345").unwrap();
    assert_eq!(read_input(&f, 5).unwrap(), b"12345");
    assert!(read_input(&f, 4).unwrap_err().contains("5 bytes"));
    // An endless device is read up to the limit only, then refused.
    let e = read_input(Path::new("/dev/zero"), 1 << 20).unwrap_err();
    assert!(e.contains("more than 1048576 bytes"), "{e}");
    assert_eq!(read_input(Path::new("/dev/null"), 10).unwrap(), b"");
    assert!(read_input(&d, 10).unwrap_err().contains("directory"));
    assert!(read_input_to_string(&f, 10).unwrap() == "12345");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn failure_kinds_map_to_exit_codes() {
    assert_eq!(FailureKind::BadInput.exit_code(), 2);
    assert_eq!(FailureKind::Failed.exit_code(), 1);
    assert_eq!(FailureKind::Interrupted.exit_code(), 130);
    let e = anyhow::Error::new(Failure::bad_input("x")).context("loading");
    assert_eq!(
        Failure::kind_of(&e, FailureKind::Failed),
        FailureKind::BadInput
    );
    let e = anyhow::anyhow!("plain");
    assert_eq!(
        Failure::kind_of(&e, FailureKind::Failed),
        FailureKind::Failed
    );
}
