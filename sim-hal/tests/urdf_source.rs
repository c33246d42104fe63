//! A scenario kept anywhere finds its arm: without `robot.urdf` the built-in Panda, with a
//! relative `robot.urdf` the file beside the scenario (not the current directory's).

use osif_sim::Scenario;
use osif_sim::scenario::UrdfSource;

#[test]
fn a_scenario_outside_the_repository_simulates_the_built_in_or_its_own_urdf() {
    let dir = std::env::temp_dir().join(format!("osif-urdf-source-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("arms")).unwrap();
    let urdf = std::fs::read_to_string(osif_testkit::paths::panda_urdf()).unwrap();
    // Heavier links, so a model from the wrong file would show in the mass matrix.
    let heavy = urdf.replace("<mass value=\"", "<mass value=\"1");
    assert_ne!(heavy, urdf);
    std::fs::write(dir.join("arms/heavy.urdf"), heavy).unwrap();
    std::fs::write(
        dir.join("own.toml"),
        "[robot]\nurdf = \"arms/heavy.urdf\"\n",
    )
    .unwrap();
    std::fs::write(dir.join("builtin.toml"), "[sim]\nseed = 3\n").unwrap();

    let builtin = Scenario::load(dir.join("builtin.toml")).unwrap();
    assert_eq!(builtin.urdf, UrdfSource::BuiltinPanda);
    let own = Scenario::load(dir.join("own.toml")).unwrap();
    assert_eq!(own.urdf, UrdfSource::File(dir.join("arms/heavy.urdf")));

    let from_file = Scenario::from_toml_str(
        "[robot]\nurdf = \"models/panda.urdf\"\n",
        &osif_testkit::paths::repo(),
    )
    .unwrap();
    let m = |s: &Scenario| s.nominal_model().unwrap().mass_matrix(&s.q0);
    assert_eq!(
        m(&builtin),
        m(&from_file),
        "the built-in Panda is models/panda.urdf"
    );
    assert_ne!(m(&own), m(&builtin), "the scenario's own URDF is used");
    let _ = std::fs::remove_dir_all(&dir);
}
