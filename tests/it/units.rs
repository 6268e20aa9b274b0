//! The shipped systemd units and the robot's ROS graph: every unit passes the real
//! `systemd-analyze verify` (in a temporary root holding stub executables at the exact paths the
//! units name), a broken unit is caught, every unit as installed on Ubuntu 20.04 / 22.04 uses only
//! directives that release's systemd (245 / 249) knows (tests/jetson-sim/systemd-directives.txt,
//! from systemd's NEWS), pepper-kit.service runs a subcommand that exists, every
//! ROS process reads the one ros.env, and the NAOqi topic prefix and password stay off the
//! launch files and command lines.

use std::collections::BTreeSet;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::Command;

use pepper_kit::provision::steps::{GRAPH_UNITS, ROS_ENV_PATH, ROS_WRAPPER_PATH, ros_graph_files};

const LINK: &str = "192.168.100.2/24";

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Every `*.service` under provisioning/systemd (the raw files, templates included).
fn shipped_units() -> Vec<(String, String)> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "service") {
                out.push(p);
            }
        }
    }
    let mut paths = vec![];
    walk(&repo("provisioning/systemd"), &mut paths);
    paths.sort();
    paths
        .iter()
        .map(|p| {
            let rel = p.strip_prefix(repo("provisioning/systemd")).unwrap().display().to_string();
            (rel, std::fs::read_to_string(p).unwrap())
        })
        .collect()
}

/// The units as `provision` installs them on a JetPack 5 or 6 Jetson, with the two of their own steps.
fn installed_units(os_version: &str) -> Vec<(String, String)> {
    let mut units: Vec<(String, String)> = ros_graph_files(os_version, LINK)
        .unwrap()
        .into_iter()
        .filter_map(|i| Some((i.path.strip_prefix("/etc/systemd/system/")?.to_string(), i.content)))
        .collect();
    for name in ["pepper-kit.service", "jetson-clocks.service"] {
        let raw = std::fs::read_to_string(repo(&format!("provisioning/systemd/{name}"))).unwrap();
        units.push((name.into(), pepper_kit::provision::systemd::installed(os_version, name, &raw)));
    }
    units
}

/// The value lines of `key=` in a unit (continuations are not used in the shipped units).
fn values<'a>(unit: &'a str, key: &str) -> Vec<&'a str> {
    unit.lines().filter_map(|l| l.trim().strip_prefix(key)?.strip_prefix('=')).map(str::trim).collect()
}

/// The program of each Exec*= line, without systemd's `-@:+!` prefixes.
fn exec_binaries(unit: &str) -> Vec<String> {
    unit.lines()
        .map(str::trim)
        .filter(|l| l.starts_with("Exec") && l.contains('='))
        .filter_map(|l| l.split_once('=').unwrap().1.split_whitespace().next())
        .map(|p| p.trim_start_matches(['-', '@', ':', '+', '!']).to_string())
        .collect()
}

/// Runs the real `systemd-analyze verify --root` on `units` (file name, content) in a fresh root
/// with the host's own unit folder (for the targets the units name) and a stub executable at
/// every path the units execute, except `missing`. Any message counts as a failure: verify only
/// warns (exit 0) about an unknown directive.
fn verify(units: &[(String, String)], missing: Option<&str>) -> Result<(), String> {
    let root = tempfile::tempdir().unwrap();
    let r = root.path();
    let sys = ["/usr/lib/systemd/system", "/lib/systemd/system"].into_iter().find(|p| Path::new(p).is_dir()).unwrap();
    std::fs::create_dir_all(r.join("usr/lib/systemd")).unwrap();
    let cp = Command::new("cp").arg("-a").arg(sys).arg(r.join("usr/lib/systemd/")).status().unwrap();
    assert!(cp.success());
    let etc = r.join("etc/systemd/system");
    std::fs::create_dir_all(&etc).unwrap();
    let mut args = vec!["verify".to_string(), "--man=no".into(), format!("--root={}", r.display())];
    for (name, content) in units {
        let name = Path::new(name).file_name().unwrap().to_str().unwrap();
        std::fs::write(etc.join(name), content).unwrap();
        args.push(format!("/etc/systemd/system/{name}"));
        for bin in exec_binaries(content) {
            assert!(bin.starts_with('/'), "{name}: {bin} is not an absolute path");
            if Some(bin.as_str()) == missing {
                continue;
            }
            let stub = r.join(bin.trim_start_matches('/'));
            std::fs::create_dir_all(stub.parent().unwrap()).unwrap();
            std::fs::write(&stub, "#!/bin/sh\nexit 0\n").unwrap();
            std::fs::set_permissions(&stub, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
    }
    let o = Command::new("systemd-analyze").args(&args).output().expect("systemd-analyze (apt-get install systemd)");
    let msg = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    if o.status.success() && msg.trim().is_empty() { Ok(()) } else { Err(format!("{}: {msg}", o.status)) }
}

#[test]
fn every_shipped_unit_passes_systemd_analyze_verify() {
    let v = Command::new("systemd-analyze").arg("--version").output().expect("systemd-analyze is installed");
    let first = String::from_utf8_lossy(&v.stdout).lines().next().unwrap_or("").to_string();
    println!("{first}");
    // It must know every directive the Jetsons' systemd does (249 on JetPack 6; Debian 12 has 252):
    // what is newer than the Jetson's own systemd is every_installed_unit_uses_only_directives_...'s.
    let version: u32 = first.split_whitespace().nth(1).and_then(|v| v.parse().ok()).unwrap_or(0);
    assert!(version >= 249, "systemd-analyze {version} is older than JetPack 6's systemd 249: {first}");
    // The raw files (one root per folder: native and container units share names)...
    let shipped = shipped_units();
    let names: BTreeSet<&str> = shipped.iter().map(|(n, _)| n.as_str()).collect();
    for want in
        ["pepper-kit.service", "jetson-clocks.service", "native/ros-master.service", "container/naoqi-driver.service"]
    {
        assert!(names.contains(want), "{want} is not shipped: {names:?}");
    }
    for dir in ["native/", "container/", ""] {
        let set: Vec<(String, String)> = shipped
            .iter()
            .filter(|(n, _)| n.strip_prefix(dir).is_some_and(|rest| !rest.contains('/')))
            .cloned()
            .collect();
        assert!(!set.is_empty());
        verify(&set, None).unwrap_or_else(|e| panic!("provisioning/systemd/{dir}: {e}"));
    }
    // ...and the units exactly as provision installs them on JetPack 5 and 6.
    for os in ["20.04", "22.04"] {
        let set = installed_units(os);
        assert_eq!(set.len(), 5);
        verify(&set, None).unwrap_or_else(|e| panic!("Ubuntu {os}: {e}"));
    }
    // The stubs stand where the units really point.
    let bins: BTreeSet<String> = installed_units("22.04")
        .iter()
        .chain(installed_units("20.04").iter())
        .flat_map(|(_, c)| exec_binaries(c))
        .collect();
    let want: BTreeSet<String> = [
        "/usr/bin/jetson_clocks",
        "/opt/pepper-kit/current/bin/pepper-kit",
        ROS_WRAPPER_PATH,
        "/usr/bin/docker",
        "/usr/bin/install",
    ]
    .map(String::from)
    .into();
    assert_eq!(bins, want);
}

#[test]
fn systemd_analyze_verify_catches_a_broken_unit() {
    let good = installed_units("20.04");
    verify(&good, None).unwrap();
    // A typo'd directive: verify exits 0 but says so, which fails.
    let mut typo = good.clone();
    typo[0].1 = typo[0].1.replace("RestartSec=", "RestartSce=");
    let e = verify(&typo, None).unwrap_err();
    assert!(e.contains("Unknown key") && e.contains("RestartSce"), "{e}");
    // A section name typo.
    let mut section = good.clone();
    section[1].1 = section[1].1.replace("[Service]", "[Servcie]");
    assert!(verify(&section, None).is_err());
    // An ExecStart binary that does not exist.
    let e = verify(&good, Some(ROS_WRAPPER_PATH)).unwrap_err();
    assert!(e.contains("pepper-kit-ros") && e.contains("not executable"), "{e}");
}

#[test]
fn the_runtime_unit_runs_a_subcommand_that_exists() {
    let unit = std::fs::read_to_string(repo("provisioning/systemd/pepper-kit.service")).unwrap();
    let exec = values(&unit, "ExecStart");
    assert_eq!(exec.len(), 1, "{exec:?}");
    let mut words = exec[0].split_whitespace();
    assert_eq!(words.next(), Some("/opt/pepper-kit/current/bin/pepper-kit"), "the deployed binary");
    // The subcommand: the words before the first option.
    let sub: Vec<&str> = words.take_while(|w| !w.starts_with('-')).collect();
    assert!(!sub.is_empty(), "{}", exec[0]);
    let o = Command::new(env!("CARGO_BIN_EXE_pepper-kit")).args(&sub).arg("--help").output().unwrap();
    assert!(
        o.status.success(),
        "pepper-kit {} --help: {}\n{}",
        sub.join(" "),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    // And its options exist: --config is a global option.
    let o = Command::new(env!("CARGO_BIN_EXE_pepper-kit")).args(["--config", "/dev/null", "--help"]).output().unwrap();
    assert!(o.status.success());
}

#[test]
fn every_ros_process_reads_the_one_ros_env() {
    for os in ["20.04", "22.04"] {
        let files = ros_graph_files(os, LINK).unwrap();
        let env = &files.iter().find(|f| f.path == ROS_ENV_PATH).unwrap().content;
        let get = |k: &str| {
            env.lines().find_map(|l| l.strip_prefix(k)?.strip_prefix('=')).unwrap_or_else(|| panic!("{k} in ros.env"))
        };
        let (uri, ip) = (get("ROS_MASTER_URI"), get("ROS_IP"));
        assert_eq!(ip, "192.168.100.2", "the Jetson's address on the Pepper link");
        assert_eq!(uri, format!("http://{ip}:11311"), "naoqi_driver dials http://<roscore_ip>:11311");
        assert!(!env.contains("{{"), "{env}");
        for (name, unit) in installed_units(os) {
            let starts_ros = ["roslaunch", "roscore", "pepper-kit run"]
                .iter()
                .any(|p| values(&unit, "ExecStart").iter().any(|e| e.contains(p)));
            if name == "jetson-clocks.service" {
                assert!(!starts_ros);
                continue;
            }
            assert!(starts_ros, "{os} {name}");
            assert!(
                values(&unit, "EnvironmentFile").contains(&ROS_ENV_PATH)
                    || unit.contains("--env-file /etc/pepper-kit/ros.env"),
                "{os} {name} does not read {ROS_ENV_PATH}"
            );
            // Inside a container the environment is docker's: it must get the same file.
            if unit.contains("docker run") {
                assert!(unit.contains("--env-file /etc/pepper-kit/ros.env --"), "{os} {name}");
                assert!(unit.contains("--network host"), "{os} {name}");
                assert!(values(&unit, "ExecStop").iter().any(|e| e.starts_with("/usr/bin/docker stop")), "{os} {name}");
            }
            // Nobody sets the addresses another way.
            for l in unit.lines().filter(|l| !l.trim_start().starts_with('#')) {
                assert!(
                    !l.contains("ROS_MASTER_URI") && !l.contains("ROS_IP") && !l.contains("__master"),
                    "{os} {name}: {l}"
                );
            }
            if name != "pepper-kit.service" {
                assert_eq!(values(&unit, "KillSignal"), ["SIGINT"], "{os} {name}: roslaunch stops cleanly on SIGINT");
                for k in ["Restart", "RestartSec", "TimeoutStopSec", "StartLimitIntervalSec", "StartLimitBurst"] {
                    assert_eq!(values(&unit, k).len(), 1, "{os} {name}: {k}");
                }
            }
        }
        // roscore listens where ROS_MASTER_URI points.
        let master = files.iter().find(|f| f.path.ends_with("/ros-master.service")).unwrap();
        assert!(master.content.contains("roscore -p 11311"));
        for f in files.iter().filter(|f| f.path.ends_with(".launch")) {
            assert!(!f.content.contains("<env") && !f.content.contains("ROS_MASTER_URI"), "{}", f.path);
        }
    }
    // The runtime comes after the graph but does not need it (it waits for a late master).
    let rt = std::fs::read_to_string(repo("provisioning/systemd/pepper-kit.service")).unwrap();
    for u in GRAPH_UNITS {
        assert!(values(&rt, "After").iter().any(|v| v.split_whitespace().any(|w| w == u)), "After={u}");
        assert!(values(&rt, "Wants").iter().any(|v| v.split_whitespace().any(|w| w == u)), "Wants={u}");
    }
    for hard in ["Requires", "BindsTo", "Requisite", "PartOf"] {
        assert!(values(&rt, hard).is_empty(), "pepper-kit.service must not {hard}= the graph");
    }
}

#[test]
fn the_naoqi_topic_prefix_and_password_are_never_written_down() {
    for os in ["20.04", "22.04"] {
        for f in ros_graph_files(os, LINK).unwrap() {
            for word in ["pepper_robot", "/naoqi_driver/", "name=\"namespace\"", "--namespace", "__ns"] {
                assert!(!f.content.contains(word), "{os} {}: {word}", f.path);
            }
            // No password on any command line a unit or launch file spells out (comments aside).
            for l in f.content.lines().filter(|l| !l.trim_start().starts_with('#')) {
                assert!(!l.contains("password:=") && !l.contains("--password"), "{os} {}: {l}", f.path);
            }
        }
    }
    // Only the naoqi driver gets the credential: by LoadCredential= on systemd 249, by a copy
    // into its private runtime folder on 245 (which has no LoadCredential=).
    for (name, unit) in installed_units("22.04") {
        let loads = values(&unit, "LoadCredential");
        assert_eq!(loads.len(), usize::from(name == "naoqi-driver.service"), "22.04 {name}");
        assert!(values(&unit, "ExecStartPre").iter().all(|e| !e.contains("/usr/bin/install")), "{name}");
    }
    for (name, unit) in installed_units("20.04") {
        assert!(values(&unit, "LoadCredential").is_empty(), "20.04 {name}");
        let copies: Vec<&str> =
            values(&unit, "ExecStartPre").into_iter().filter(|e| e.starts_with("+/usr/bin/install")).collect();
        if name == "naoqi-driver.service" {
            let run = "/run/naoqi-driver-credentials";
            assert_eq!(
                copies,
                [format!("+/usr/bin/install -m 0400 -o pepper-kit -- /etc/pepper-kit/naoqi-credentials {run}/naoqi")]
            );
            assert_eq!(values(&unit, "RuntimeDirectory"), ["naoqi-driver-credentials"]);
            assert_eq!(values(&unit, "RuntimeDirectoryMode"), ["0700"]);
            assert!(values(&unit, "Environment").contains(&format!("CREDENTIALS_DIRECTORY={run}").as_str()));
        } else {
            assert!(copies.is_empty(), "20.04 {name}");
        }
    }
}

/// Runs the shipped wrapper with `env` and returns the environment it passes on.
fn wrapper_env(port: &str, cred: Option<&str>) -> String {
    let d = tempfile::tempdir().unwrap();
    let mut cmd = Command::new("bash");
    cmd.arg(repo("provisioning/ros/pepper-kit-ros")).arg("env").env("NAOQI_PORT", port);
    cmd.env_remove("NAOQI_USER").env_remove("NAOQI_PASSWORD").env_remove("CREDENTIALS_DIRECTORY");
    if let Some(c) = cred {
        std::fs::write(d.path().join("naoqi"), c).unwrap();
        cmd.env("CREDENTIALS_DIRECTORY", d.path());
    }
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

#[test]
fn the_wrapper_passes_naoqi_29_credentials_in_the_environment_only() {
    // The file the naoqi step writes, with a password holding '=' and spaces.
    let cred = "user=nao\npassword=s3cret = pw=\n";
    let env = wrapper_env("9503", Some(cred));
    assert!(env.lines().any(|l| l == "NAOQI_USER=nao"), "{env}");
    assert!(env.lines().any(|l| l == "NAOQI_PASSWORD=s3cret = pw="), "{env}");
    // Older robots (9559) get no credentials even when a file is there, and none without one.
    assert!(!wrapper_env("9559", Some(cred)).contains("NAOQI_PASSWORD"));
    assert!(!wrapper_env("9503", None).contains("NAOQI_PASSWORD"));
    // The placeholder of robots before 2.9 holds no key.
    let env = wrapper_env("9503", Some("# NAOqi before 2.9 takes no credentials\n"));
    assert!(!env.contains("NAOQI_USER") && !env.contains("NAOQI_PASSWORD"));
}

#[test]
fn the_graph_follows_the_ubuntu_release() {
    let native = ros_graph_files("20.04", LINK).unwrap();
    let container = ros_graph_files("22.04", LINK).unwrap();
    let unit = |fs: &[pepper_kit::provision::steps::Installed], n: &str| {
        fs.iter().find(|f| f.path == format!("/etc/systemd/system/{n}")).unwrap().content.clone()
    };
    for n in GRAPH_UNITS {
        let (a, b) = (unit(&native, n), unit(&container, n));
        assert!(!a.contains("docker") && a.contains(&format!("ExecStart={ROS_WRAPPER_PATH} ros")), "{n}: {a}");
        assert!(values(&a, "User") == ["pepper-kit"], "{n}: native ROS runs as the runtime user");
        assert!(
            b.contains("docker run --rm --name ")
                && b.contains(&format!(
                    "{} pepper-kit-ros ros",
                    pepper_kit::provision::steps::ros_image(&Default::default())
                )),
            "{n}: {b}"
        );
        assert!(!b.contains("{{"), "{n}");
    }
    assert!(unit(&container, "realsense-camera.service").contains("--volume /dev/bus/usb:/dev/bus/usb"));
    let e = ros_graph_files("24.04", LINK).unwrap_err().to_string();
    assert!(e.contains("neither 20.04"), "{e}");
    assert!(ros_graph_files("20.04", "pepper").is_err());
}

/// The first systemd version of each directive the table lists (tests/jetson-sim/systemd-directives.txt,
/// from systemd's NEWS).
fn directive_versions() -> std::collections::BTreeMap<String, u32> {
    let text = std::fs::read_to_string(repo("tests/jetson-sim/systemd-directives.txt")).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let (k, v) = l.split_once(' ').unwrap();
            (k.to_string(), v.trim().parse().unwrap())
        })
        .collect()
}

/// `KEY (needs N)` for every directive of `unit` newer than systemd `version`.
fn too_new(unit: &str, version: u32, table: &std::collections::BTreeMap<String, u32>) -> Vec<String> {
    unit.lines()
        .map(str::trim)
        .filter(|l| !l.starts_with('#') && !l.starts_with(';') && !l.starts_with('['))
        .filter_map(|l| l.split_once('=').map(|(k, _)| k.trim()))
        .filter_map(|k| table.get(k).filter(|&&v| v > version).map(|v| format!("{k}= (needs systemd {v})")))
        .collect()
}

#[test]
fn every_installed_unit_uses_only_directives_the_releases_systemd_knows() {
    let table = directive_versions();
    assert_eq!(table.get("LoadCredential"), Some(&247), "systemd NEWS, CHANGES WITH 247");
    // Ubuntu 20.04 (JetPack 5) ships systemd 245, Ubuntu 22.04 (JetPack 6) systemd 249; a newer
    // directive is logged and ignored there ("Unknown key name ..., ignoring.").
    let mut bad = vec![];
    for (os, systemd) in [("20.04", 245), ("22.04", 249)] {
        for (name, unit) in installed_units(os) {
            for d in too_new(&unit, systemd, &table) {
                bad.push(format!("Ubuntu {os} (systemd {systemd}) {name}: {d}"));
            }
        }
    }
    assert!(bad.is_empty(), "directives the host's systemd would ignore:\n{}", bad.join("\n"));
    // The check itself catches one.
    assert_eq!(too_new("[Service]\nExitType=cgroup\n", 249, &table), ["ExitType= (needs systemd 250)"]);
    assert!(too_new("[Service]\nLoadCredential=a:/b\n", 247, &table).is_empty());
}

#[test]
fn mutation_load_credential_on_jetpack5_is_caught() {
    // The wrong fact issue 9 found: the shipped naoqi-driver.service installed as it is on
    // Ubuntu 20.04 (systemd 245), LoadCredential= and all.
    let table = directive_versions();
    let raw = std::fs::read_to_string(repo("provisioning/systemd/native/naoqi-driver.service")).unwrap();
    assert_eq!(too_new(&raw, 245, &table), ["LoadCredential= (needs systemd 247)"]);
    // As provision installs it there, the same check passes.
    let installed = installed_units("20.04").into_iter().find(|(n, _)| n == "naoqi-driver.service").unwrap().1;
    assert!(too_new(&installed, 245, &table).is_empty(), "{installed}");
}
