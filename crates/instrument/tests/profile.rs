//! Profile parsing: the shipped profiles parse; malformed ones fail with errors that name
//! the key and the line.

use specula_instrument::profile::{DEFAULT_PROFILE_TOML, ErrorCheck, GRBL_PROFILE_TOML};
use specula_instrument::{Axis, DeviceKind, Profile, ProfileError, SimConfig};

fn err(text: &str) -> ProfileError {
    Profile::from_toml_str(text, "lab.toml").expect_err("the profile must be rejected")
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .map(|i| i + 1)
        .unwrap_or_else(|| panic!("{needle} not in the profile"))
}

#[test]
fn the_default_profile_times_scans_as_the_simulator_runs_them() {
    let p = Profile::default_sim();
    let sim = SimConfig::default();
    // The simulator's speeds.
    assert_eq!(p.timing.axis_deg_per_s, sim.speed_deg_s);
    assert_eq!(p.timing.wavelength_nm_per_s, sim.wavelength_speed_nm_s);
    let t = p.timing();
    assert_eq!(t.axis_deg_per_s, 20.0);
    assert_eq!(t.wavelength_nm_per_s, 1000.0);
    // Commands per operation, 1 ms each, no settle_ms: a move is MOVE, SYST:ERR?
    // and *OPC?; λ is WAV, SYST:ERR? and *OPC?; the analyzer and the shutter are
    // the set and SYST:ERR?; a read is READ? alone.
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    assert!(close(t.settle_s, 0.003), "{}", t.settle_s);
    assert!(close(t.wavelength_change_s, 0.003));
    assert!(close(t.analyzer_change_s, 0.002));
    assert!(close(t.shutter_s, 0.002));
    assert!(close(t.read_overhead_s, 0.001));
    assert_eq!(t.integration_scale, 1.0);
    // A goniometer with settle_ms = 250 and 5 ms per command.
    let slow = DEFAULT_PROFILE_TOML
        .replace("settle_ms = 0", "settle_ms = 250")
        .replace("command_ms = 1.0", "command_ms = 5.0");
    let t = Profile::from_toml_str(&slow, "slow.toml").unwrap().timing();
    assert!(close(t.settle_s, 0.25 + 3.0 * 0.005), "{}", t.settle_s);
    assert!(close(t.read_overhead_s, 0.005));
    // Bad values name their key.
    let e = err(&DEFAULT_PROFILE_TOML.replace("axis_deg_per_s = 20.0", "axis_deg_per_s = -1"));
    assert!(e.to_string().contains("timing.axis_deg_per_s"), "{e}");
    let e = err(&DEFAULT_PROFILE_TOML.replace("command_ms = 1.0", "command_ms = 1.0\nspeed = 3"));
    assert!(e.to_string().contains("speed"), "{e}");
}

#[test]
fn the_default_profile_parses_and_matches_the_simulator() {
    let p = Profile::default_sim();
    assert_eq!(p.ports.len(), 1);
    assert_eq!(p.ports["main"].baud, 115200);
    assert_eq!(p.devices.len(), 5);
    let g = p.device(DeviceKind::Goniometer).unwrap();
    assert_eq!(g.axes[&Axis::ThetaR].code.as_deref(), Some("THETAR"));
    assert_eq!(g.axes[&Axis::ThetaI].min_deg, -90.0);
    assert_eq!(g.axes[&Axis::PhiR].max_deg, 360.0);
    assert_eq!(g.error_check, ErrorCheck::AfterSet);
    assert!(g.op("move").unwrap().wait_done);
    assert_eq!(
        g.op("move").unwrap().send.render("THETAR", "30.0000"),
        "MOVE:THETAR 30.0000"
    );
    // Ω_r of the profile is the simulator's, so Eq. (1) closes.
    assert_eq!(p.constants.omega_r_sr, SimConfig::default().omega_r_sr);
    assert!((p.constants.angular_resolution_deg - 2.0 / 60.0).abs() < 1e-6);
    // The built-in text is the shipped file.
    let on_disk = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/profiles/default.toml"
    ))
    .unwrap();
    assert_eq!(on_disk, DEFAULT_PROFILE_TOML);
}

#[test]
fn the_grbl_profile_parses() {
    let p = Profile::example_grbl();
    assert_eq!(p.ports.len(), 2);
    let g = p.device(DeviceKind::Goniometer).unwrap();
    assert_eq!(g.port, "motion");
    assert_eq!(g.axes[&Axis::ThetaI].code.as_deref(), Some("X"));
    assert_eq!(g.axes[&Axis::PhiR].code.as_deref(), Some("A"));
    assert!(g.ack_reply.is_some() && g.error_reply.is_some());
    assert_eq!(g.op("position").unwrap().terminator.as_deref(), Some(""));
    assert_eq!(p.device(DeviceKind::Detector).unwrap().port, "optics");
    let on_disk =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/profiles/grbl.toml"))
            .unwrap();
    assert_eq!(on_disk, GRBL_PROFILE_TOML);
}

#[test]
fn malformed_toml_reports_the_line() {
    let text = DEFAULT_PROFILE_TOML.replacen("baud = 115200", "baud = = 115200", 1);
    let e = err(&text);
    assert_eq!(e.line, Some(line_of(&text, "baud = = 115200")), "{e}");
    assert!(e.to_string().starts_with("profile lab.toml:"), "{e}");
    assert!(!e.to_string().contains('\n'), "one line: {e}");
}

#[test]
fn a_missing_key_is_named_with_its_line() {
    // The detector loses its port.
    let text = DEFAULT_PROFILE_TOML.replacen(
        "[devices.detector]\nport = \"main\"\n",
        "[devices.detector]\n",
        1,
    );
    assert_ne!(text, DEFAULT_PROFILE_TOML);
    let e = err(&text);
    assert!(e.message.contains("port"), "{e}");
    assert_eq!(e.key, "devices.detector", "{e}");
    assert_eq!(e.line, Some(line_of(&text, "[devices.detector]")), "{e}");

    // A required operation is missing.
    let text = DEFAULT_PROFILE_TOML.replacen(
        "read = { send = \"READ?\"",
        "# read = { send = \"READ?\"",
        1,
    );
    let e = err(&text);
    assert_eq!(e.key, "devices.detector.read", "{e}");
    assert!(e.line.is_some(), "{e}");

    // An axis is missing.
    let text = DEFAULT_PROFILE_TOML.replacen(
        "[devices.goniometer.axes.phi_i]\ncode = \"PHII\"\nmin_deg = 0.0\nmax_deg = 360.0\n",
        "",
        1,
    );
    assert_ne!(text, DEFAULT_PROFILE_TOML);
    let e = err(&text);
    assert_eq!(e.key, "devices.goniometer.axes.phi_i", "{e}");
}

#[test]
fn a_bad_regex_is_named_with_its_line() {
    let text = DEFAULT_PROFILE_TOML.replacen(
        "position = { send = \"POS:{axis}?\", reply = '^(?P<value>",
        "position = { send = \"POS:{axis}?\", reply = '^((?P<value>",
        1,
    );
    assert_ne!(text, DEFAULT_PROFILE_TOML);
    let e = err(&text);
    assert_eq!(e.key, "devices.goniometer.position.reply", "{e}");
    assert_eq!(e.line, Some(line_of(&text, "position = { send")), "{e}");
    assert!(e.message.contains("regular expression"), "{e}");
    let shown = e.to_string();
    assert!(
        shown.contains("lab.toml:") && shown.contains("devices.goniometer.position.reply"),
        "{shown}"
    );
}

#[test]
fn typos_wrong_types_and_bad_references_are_caught() {
    // An unknown key.
    let text = DEFAULT_PROFILE_TOML.replacen("retries = 2", "retires = 2", 1);
    let e = err(&text);
    assert!(e.message.contains("retires"), "{e}");
    assert_eq!(e.key, "retires", "{e}");
    assert_eq!(e.line, Some(line_of(&text, "retires = 2")), "{e}");

    // A wrong type.
    let text = DEFAULT_PROFILE_TOML.replacen("baud = 115200", "baud = \"fast\"", 1);
    let e = err(&text);
    assert_eq!(e.line, Some(line_of(&text, "baud = \"fast\"")), "{e}");

    // A device on a port that does not exist.
    let text = DEFAULT_PROFILE_TOML.replacen(
        "[devices.shutter]\nport = \"main\"",
        "[devices.shutter]\nport = \"aux\"",
        1,
    );
    let e = err(&text);
    assert_eq!(e.key, "devices.shutter.port", "{e}");
    assert!(e.message.contains("aux"), "{e}");
    assert_eq!(e.line, Some(line_of(&text, "port = \"aux\"")), "{e}");

    // An unknown placeholder.
    let text = DEFAULT_PROFILE_TOML.replacen("WAV {value}", "WAV {nm}", 1);
    let e = err(&text);
    assert_eq!(e.key, "devices.wavelength.set.send", "{e}");
    assert!(e.message.contains("{nm}"), "{e}");

    // Soft limits upside down.
    let text = DEFAULT_PROFILE_TOML.replacen(
        "code = \"THETAR\"\nmin_deg = -90.0\nmax_deg = 90.0",
        "code = \"THETAR\"\nmin_deg = 90.0\nmax_deg = -90.0",
        1,
    );
    let e = err(&text);
    assert_eq!(e.key, "devices.goniometer.axes.theta_r.max_deg", "{e}");

    // An operation the device does not have.
    let text = DEFAULT_PROFILE_TOML.replacen(
        "values = { open = \"OPEN\", closed = \"CLOSE\" }",
        "values = { open = \"OPEN\", closed = \"CLOSE\" }\nread = { send = \"X?\", reply = '.' }",
        1,
    );
    let e = err(&text);
    assert_eq!(e.key, "devices.shutter.read", "{e}");

    // An error query without a `code` group.
    let text = DEFAULT_PROFILE_TOML.replacen(
        "error_query = { send = \"SYST:ERR?\", reply = '^(?P<code>[+-]?\\d+),\"(?P<message>[^\"]*)\"$' }\nmove",
        "error_query = { send = \"SYST:ERR?\", reply = '^.*$' }\nmove",
        1,
    );
    assert_ne!(text, DEFAULT_PROFILE_TOML);
    let e = err(&text);
    assert_eq!(e.key, "devices.goniometer.error_query.reply", "{e}");

    // Not TOML at all, and empty.
    assert!(err("this is not toml").line.is_some());
    assert!(err("").message.contains("profile"));
}

#[test]
fn a_lab_profile_with_a_fixed_axis_parses() {
    let text = DEFAULT_PROFILE_TOML.replacen(
        "[devices.goniometer.axes.phi_i]\ncode = \"PHII\"\nmin_deg = 0.0\nmax_deg = 360.0",
        "[devices.goniometer.axes.phi_i]\nfixed_deg = 0.0",
        1,
    );
    let p = Profile::from_toml_str(&text, "lab.toml").unwrap();
    let a = &p.device(DeviceKind::Goniometer).unwrap().axes[&Axis::PhiI];
    assert_eq!((a.code.as_deref(), a.min_deg, a.max_deg), (None, 0.0, 0.0));
}

/// The default profile plus an `[uncertainty]` table (before `[ports…]`).
fn with_uncertainty(table: &str) -> String {
    let at = DEFAULT_PROFILE_TOML
        .find("\n[ports")
        .expect("a [ports] table");
    let mut text = DEFAULT_PROFILE_TOML.to_string();
    text.insert_str(at, &format!("\n[uncertainty]\n{table}\n"));
    text
}

#[test]
fn the_uncertainty_table_is_optional_and_interpolates_the_mirror() {
    // Without the table: nothing characterised.
    let p = Profile::default_sim();
    let u = p.uncertainty.at(1550.0);
    assert_eq!(u, specula_brdf::InstrumentUncertainty::default());
    let text = with_uncertainty(
        "omega_r_rel = 0.005\ntheta_i_deg = 0.02\ntheta_r_deg = 0.03\nphi_r_deg = 0.05\n\
         bandwidth_nm = 5.0\nnonlinearity_rel = 0.002\n\
         mirror = [[1200.0, 0.970, 0.004], [2400.0, 0.982, 0.002]]",
    );
    let p = Profile::from_toml_str(&text, "lab.toml").unwrap();
    let u = p.uncertainty.at(1500.0);
    assert_eq!(u.omega_r_rel, Some(0.005));
    assert_eq!(u.theta_r_deg, Some(0.03));
    assert_eq!(u.bandwidth_nm, Some(5.0));
    // 1500 nm is a quarter of the way: R = 0.970 + 0.25 · 0.012 = 0.973, u = 0.0035.
    let (r, ur) = u.mirror_reflectance.unwrap();
    assert!(
        (r - 0.973).abs() < 1e-12 && (ur - 0.0035).abs() < 1e-12,
        "{r} {ur}"
    );
    // Outside the mirror's table it is not characterised.
    assert_eq!(p.uncertainty.at(2500.0).mirror_reflectance, None);
}

#[test]
fn bad_uncertainty_constants_are_named_with_their_line() {
    for (table, key, needle) in [
        (
            "theta_i_deg = -0.1",
            "uncertainty.theta_i_deg",
            "theta_i_deg = -0.1",
        ),
        (
            "omega_r_rel = 1.5",
            "uncertainty.omega_r_rel",
            "omega_r_rel = 1.5",
        ),
        (
            "mirror = [[2400.0, 0.98, 0.002], [1200.0, 0.97, 0.004]]",
            "uncertainty.mirror",
            "mirror = ",
        ),
        (
            "mirror = [[1200.0, 1.2, 0.004]]",
            "uncertainty.mirror",
            "mirror = ",
        ),
    ] {
        let text = with_uncertainty(table);
        let e = err(&text);
        assert_eq!(e.key, key, "{e}");
        assert_eq!(e.line, Some(line_of(&text, needle)), "{e}");
    }
    let e = err(&with_uncertainty("theta_deg = 0.1"));
    assert!(e.to_string().contains("theta_deg"), "{e}");
}
