//! Tests of the output files: destinations, atomic writes, refusing inputs.

use super::*;

#[test]
fn destinations_follow_links_and_refuse_folders() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a.jsonl");
    std::fs::write(&file, b"x").unwrap();
    assert_eq!(Destination::of(&file).unwrap(), Destination::File(file.clone()));
    let new = dir.path().join("new.jsonl");
    assert_eq!(Destination::of(&new).unwrap(), Destination::File(new));
    assert!(Destination::of(dir.path()).unwrap_err().to_string().contains("is a folder"));
    let orphan = dir.path().join("missing").join("x.jsonl");
    assert!(Destination::of(&orphan).unwrap_err().to_string().contains("does not exist"));
    #[cfg(unix)]
    {
        let link = dir.path().join("link.jsonl");
        std::os::unix::fs::symlink("a.jsonl", &link).unwrap();
        assert_eq!(Destination::of(&link).unwrap(), Destination::File(dir.path().join("a.jsonl")));
        let cycle = dir.path().join("cycle");
        std::os::unix::fs::symlink("cycle", &cycle).unwrap();
        assert!(Destination::of(&cycle).unwrap_err().to_string().contains("symbolic links"));
    }
}

#[test]
fn output_file_appears_only_on_commit_and_keeps_a_link() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("t.jsonl");
    std::fs::write(&target, b"old\n").unwrap();
    let link = dir.path().join("link.jsonl");
    #[cfg(unix)]
    std::os::unix::fs::symlink(&target, &link).unwrap();
    #[cfg(not(unix))]
    std::fs::copy(&target, &link).unwrap();
    let mut f = OutputFile::create(&link).unwrap();
    f.writer().write_all(b"new\n").unwrap();
    assert_eq!(std::fs::read(&link).unwrap(), b"old\n", "nothing replaced before the commit");
    f.commit().unwrap();
    assert_eq!(std::fs::read(&link).unwrap(), b"new\n");
    #[cfg(unix)]
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link stays a link");
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left.len(), 2, "no temporary left: {left:?}");
}

#[test]
fn inputs_are_refused_as_outputs_by_identity() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.png");
    std::fs::write(&input, b"x").unwrap();
    let dotted = dir.path().join("sub").join("..").join("in.png");
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    assert!(refuse_inputs("--out", &dotted, [input.as_path()]).is_err());
    assert!(refuse_inputs("--out", &dir.path().join("other.png"), [input.as_path()]).is_ok());
    assert!(refuse_input_folders("--overlay", &dir.path().join("sub").join(".."), [input.as_path()]).is_err());
    assert!(refuse_input_folders("--overlay", &dir.path().join("sub"), [input.as_path()]).is_ok());
}
