//! The `[controller]` section of scene files: what parses, what is refused with a message that
//! names the file and the setting (never a panic), and the old `[control]` spelling.

use crowntwin::control::Mode;
use crowntwin::scene::Scene;

const HEAD: &str = "[scene]\nname = \"t\"\nduration_s = 5.0\n[rig]\nair_pressure_bar = 6.0\n[wave]\nkind = \"wave2\"\n";

fn parse(controller: &str) -> Result<Scene, String> {
    Scene::parse(&format!("{HEAD}{controller}"), "t.toml", None).map_err(|e| e.to_string())
}

#[test]
fn old_control_section_and_none_are_follow() {
    assert_eq!(
        parse("[control]\nmode = \"follow\"\n").unwrap().file.controller.mode,
        Mode::Follow
    );
    assert_eq!(parse("").unwrap().file.controller.mode, Mode::Follow);
    let s = parse("[controller]\nmode = \"ffb\"\nsetpoint_N = 1860.0\nP = 0.4\nTi_s = 0.1\n").unwrap();
    assert_eq!(s.file.controller.id(), "ffb+lugre@mru");
}

#[test]
fn bad_settings_are_errors_naming_file_and_field() {
    for (text, needle) in [
        ("[controller]\nmode = \"fb\"\n", "setpoint_N"),
        ("[controller]\nmode = \"ffb\"\nsetpoint_N = 9000.0\n", "setpoint_N"),
        ("[controller]\nmode = \"fb\"\nsetpoint_N = 1860.0\nP = -1.0\n", "P"),
        ("[controller]\nmode = \"magic\"\n", "magic"),
        ("[controller]\nmode = \"fb\"\nsetpoint_N = 1860.0\ngain = 3\n", "gain"),
        (
            "[controller]\nmode = \"fb\"\nsetpoint_N = 1860.0\n[controller.chebyshev]\ncutoff_hz = 30.0\n",
            "cutoff_hz",
        ),
        (
            "[controller]\nmode = \"mpc\"\nsetpoint_N = 1860.0\n[controller.mpc]\nhorizon = 400\n",
            "horizon",
        ),
        ("[controller]\nmode = \"ff\"\n[controller.lugre]\nfs = 10.0\n", "lugre"),
        (
            "[controller]\nmode = \"follow\"\ndesign_model = \"/nonexistent/model.toml\"\n",
            "design_model",
        ),
    ] {
        let e = parse(text).err().unwrap_or_else(|| panic!("accepted: {text}"));
        assert!(e.contains("t.toml") && e.contains(needle), "{e}");
    }
}
