//! Bad hand descriptions give clear errors naming the file and the element.

use dgrasp::sim::urdf::{parse_urdf, HandAnnotations};

fn no_annotations() -> HandAnnotations {
    HandAnnotations {
        keypoint_joints: vec![],
        contact_links: vec![],
    }
}

fn err(text: &str) -> String {
    parse_urdf(text, "hand.urdf", &no_annotations())
        .unwrap_err()
        .to_string()
}

const GOOD: &str = r#"<?xml version="0.0" ?>
<robot name="r">
  <link name="a"/>
  <link name="b"><collision><geometry><capsule radius="0.01" length="0.02"/></geometry></collision></link>
  <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1"/><dynamics damping="1.0"/></joint>
</robot>"#;

#[test]
fn accepts_version_0_0_header_and_limit_without_velocity() {
    let m = parse_urdf(GOOD, "hand.urdf", &no_annotations()).unwrap();
    assert_eq!(m.num_dofs(), 1);
    assert_eq!(m.joints[0].damping, 1.0);
}

#[test]
fn unknown_joint_type() {
    let e = err(&GOOD.replace("type=\"revolute\"", "type=\"planar\""));
    assert!(
        e.starts_with("hand.urdf: joint 'j': unknown joint type 'planar'"),
        "{e}"
    );
}

#[test]
fn missing_limit() {
    let e = err(&GOOD.replace("<limit lower=\"-1\" upper=\"1\" effort=\"1\"/>", ""));
    assert!(
        e.contains("joint 'j'") && e.contains("without <limit"),
        "{e}"
    );
}

#[test]
fn malformed_number() {
    let e = err(&GOOD.replace("lower=\"-1\"", "lower=\"minus one\""));
    assert!(
        e.contains("joint 'j' <limit> @lower") && e.contains("minus one"),
        "{e}"
    );
}

#[test]
fn missing_child_link() {
    let e = err(&GOOD.replace("<child link=\"b\"/>", "<child link=\"zz\"/>"));
    assert!(e.contains("zz"), "{e}");
}

#[test]
fn bad_shape() {
    let e = err(&GOOD.replace("radius=\"0.01\"", "radius=\"-0.01\""));
    assert!(e.contains("link 'b' shape"), "{e}");
    let e = err(&GOOD.replace("<capsule radius=\"0.01\" length=\"0.02\"/>", "<torus/>"));
    assert!(e.contains("unknown shape <torus>"), "{e}");
}

#[test]
fn not_xml() {
    let e = err("<robot");
    assert!(e.starts_with("hand.urdf: xml:"), "{e}");
}

#[test]
fn missing_file_names_the_path() {
    let e = dgrasp::sim::urdf::load_urdf(
        std::path::Path::new("/nonexistent/hand.urdf"),
        &no_annotations(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.starts_with("/nonexistent/hand.urdf: file: cannot read"),
        "{e}"
    );
}
