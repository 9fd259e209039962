//! Hostile URDF inputs (issue #14): nesting deep enough to overflow the
//! parser's stack, oversized files, duplicate names and a wrong root element
//! are errors that name the file and what was expected, never a crash.

use us_core::robot::{Robot, RobotError, MAX_URDF_BYTES, MAX_URDF_DEPTH, UR5E_PROBE_URDF};

/// `<robot>` holding one link whose `<visual>` holds `extra` levels of nested `<x>`.
fn nested(extra: usize) -> String {
    let mut s = String::from(
        r#"<robot name="deep"><link name="a"><visual><geometry><box size="1 1 1"/></geometry>"#,
    );
    s.push_str(&"<x>".repeat(extra));
    s.push_str(&"</x>".repeat(extra));
    s.push_str("</visual></link></robot>");
    s
}

/// A file under the system temp dir, removed on drop.
struct TempFile(std::path::PathBuf);

impl TempFile {
    fn new(name: &str, text: &str) -> Self {
        let path = std::env::temp_dir().join(format!("us_urdf_{}_{name}", std::process::id()));
        std::fs::write(&path, text).unwrap();
        Self(path)
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

#[test]
fn a_hundred_thousand_nested_elements_are_rejected_naming_the_file_and_the_limit() {
    // The tester's file: 100,000 levels, 700 kB. The old loader overflowed the stack here.
    let f = TempFile::new("deep.urdf", &nested(100_000));
    let e = Robot::from_urdf_file(&f.0).unwrap_err();
    assert!(
        matches!(e, RobotError::TooDeep { limit, .. } if limit == MAX_URDF_DEPTH),
        "{e:?}"
    );
    let msg = e.to_string();
    assert!(msg.contains(&f.0.display().to_string()), "{msg}");
    assert!(msg.contains(&MAX_URDF_DEPTH.to_string()), "{msg}");
}

#[test]
fn nesting_up_to_the_limit_loads_and_one_more_level_does_not() {
    // robot (1), link (2), visual (3): the limit leaves MAX_URDF_DEPTH - 3 levels of <x>.
    let r = Robot::from_urdf_str(&nested(MAX_URDF_DEPTH - 3)).unwrap();
    assert_eq!(r.link_names(), ["a"]);
    let e = Robot::from_urdf_str(&nested(MAX_URDF_DEPTH - 2)).unwrap_err();
    assert!(matches!(e, RobotError::TooDeep { line: 1, .. }), "{e:?}");
}

#[test]
fn markup_that_hides_tags_from_a_naive_scan_is_still_counted() {
    // Each opening ends where the parser (not a quote- or `?>`-matching scan)
    // resumes reading elements: the deep nesting after it must be found.
    let n = 50_000;
    let deep = format!("{}{}", "<x>".repeat(n), "</x>".repeat(n));
    for (open, close) in [
        // An attribute *named* `'`, whose value holds `>`.
        (r#"<robot name="r" '=">">"#, "</robot>"),
        // A processing instruction ends at the first `>` after a `?`.
        ("<robot name=\"r\"><? pi ? >", "</robot>"),
        // A DOCTYPE ends at its first `>`, whatever brackets it opened.
        ("<!DOCTYPE robot [ > <robot name=\"r\">", "</robot>"),
        // `<` inside a tag name is part of the name.
        ("<robot name=\"r\"><a<b>", "</a<b></robot>"),
    ] {
        let text = format!("{open}{deep}{close}");
        match Robot::from_urdf_str(&text) {
            Err(RobotError::TooDeep { .. }) => {}
            other => panic!("{open:?}: expected TooDeep, got {other:?}"),
        }
    }
}

#[test]
fn comments_cdata_pis_and_doctype_do_not_disturb_a_valid_file() {
    let text = format!(
        "<?xml version=\"1.0\"?>\n<!DOCTYPE robot>\n<!-- a <b> c -->\n{}\n<!-- trailing -->\n",
        UR5E_PROBE_URDF.trim_start_matches(|c| c != '\n').replacen(
            "<link",
            "<![CDATA[<<<]]><?note a > b?><link",
            1
        )
    );
    let r = Robot::from_urdf_str(&text).unwrap();
    assert_eq!(r.dof(), 6);
}

#[test]
fn an_oversized_file_is_rejected_naming_its_size_and_the_limit() {
    let mut text = String::from("<robot name=\"big\"><link name=\"a\"/>");
    text.push_str(&" ".repeat(MAX_URDF_BYTES));
    text.push_str("</robot>");
    let e = Robot::from_urdf_str(&text).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, RobotError::TooLarge { .. }), "{e:?}");
    assert!(
        msg.contains(&text.len().to_string()) && msg.contains(&MAX_URDF_BYTES.to_string()),
        "{msg}"
    );
}

#[test]
fn duplicate_joint_names_are_rejected_naming_the_joint() {
    let s = r#"<robot name="d">
      <link name="a"/><link name="b"/><link name="c"/>
      <joint name="j" type="continuous"><parent link="a"/><child link="b"/></joint>
      <joint name="j" type="continuous"><parent link="b"/><child link="c"/></joint>
    </robot>"#;
    let e = Robot::from_urdf_str(s).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, RobotError::InvalidTree { .. }), "{e:?}");
    assert!(
        msg.contains("joint `j` is defined twice") && msg.contains("expected unique joint names"),
        "{msg}"
    );
}

#[test]
fn duplicate_link_names_are_rejected_naming_the_link() {
    let s = r#"<robot name="d">
      <link name="a"/><link name="b"/><link name="b"/>
      <joint name="j" type="continuous"><parent link="a"/><child link="b"/></joint>
    </robot>"#;
    let msg = Robot::from_urdf_str(s).unwrap_err().to_string();
    assert!(
        msg.contains("link `b` is defined twice") && msg.contains("expected unique link names"),
        "{msg}"
    );
    // Also when one of them is an empty `<link>` pair rather than `<link/>`.
    let s = r#"<robot name="d"><link name="a"></link><link name="a"/></robot>"#;
    let msg = Robot::from_urdf_str(s).unwrap_err().to_string();
    assert!(msg.contains("link `a` is defined twice"), "{msg}");
}

#[test]
fn a_root_other_than_robot_is_rejected_naming_what_was_found() {
    let f = TempFile::new("sdf.urdf", r#"<sdf name="x"><link name="a"/></sdf>"#);
    let e = Robot::from_urdf_file(&f.0).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, RobotError::WrongRoot { .. }), "{e:?}");
    assert!(
        msg.contains(&f.0.display().to_string())
            && msg.contains("<sdf>")
            && msg.contains("expected one <robot> element"),
        "{msg}"
    );
    // urdf-rs stops after the first element: whatever follows must not go unnoticed.
    let s = r#"<robot name="x"><link name="a"/></robot><robot name="y"><link name="b"/></robot>"#;
    let msg = Robot::from_urdf_str(s).unwrap_err().to_string();
    assert!(msg.contains("a second top-level element <robot>"), "{msg}");
}
