//! The Python decoder in docs/wire.md, run on frames this crate encodes.

use skein_formation::message::{MessageKind, StateMessage};
use skein_law::Envelope;
use skein_wire::{formation_id, Codec};
use std::path::Path;
use std::process::Command;

fn snippet() -> String {
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/wire.md"))
            .unwrap();
    let start = doc
        .find("```python\n")
        .expect("a python block in docs/wire.md")
        + 10;
    let end = start + doc[start..].find("```").unwrap();
    doc[start..end].to_string()
}

#[test]
fn the_documented_python_decoder_reads_our_frames() {
    let key = b"a-formation-key-of-32-bytes-----";
    let codec = Codec::new(formation_id("pair-hover-self"), key).unwrap();
    let msg = StateMessage {
        sender: 2,
        seq: 41,
        stamp_s: 7.25,
        kind: MessageKind::Trigger,
        delta_hat: [0.5, -0.25, 0.125, 1.5, -2.5, 3.5],
        z: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        feedback_mps2: [-0.75, 0.5, 0.0625],
        output_error_m: [0.001, -0.002, 0.004],
        next_due_s: 7.5,
    };
    let msg = Envelope::seal(msg.header(), &msg).unwrap();
    let dir = std::env::temp_dir().join(format!("skein-wire-py-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("good.bin");
    std::fs::write(&good, codec.encode(&msg)).unwrap();
    let mut forged = codec.encode(&msg);
    forged[40] ^= 1;
    let bad = dir.join("bad.bin");
    std::fs::write(&bad, forged).unwrap();
    let script = format!(
        "{}\nimport sys\nkey = {:?}.encode()\nm = decode(open(sys.argv[1], 'rb').read(), key, 'pair-hover-self')\nprint(m['kind'], m['sender'], m['seq'], m['stamp_s'], ' '.join(repr(v) for v in m['delta_hat'] + m['z'] + m['feedback_mps2'] + m['output_error_m']), m['next_due_s'])\ntry:\n    decode(open(sys.argv[2], 'rb').read(), key, 'pair-hover-self')\n    print('forged accepted')\nexcept ValueError as e:\n    print('forged rejected:', e)\n",
        snippet(),
        std::str::from_utf8(key).unwrap()
    );
    let out = match Command::new("python3")
        .arg("-c")
        .arg(&script)
        .arg(&good)
        .arg(&bad)
        .output()
    {
        Ok(o) => o,
        Err(e) => {
            skein_testkit::have(
                false,
                &format!("python3 not runnable ({e})"),
                "install CPython 3",
            );
            return;
        }
    };
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "trigger 2 41 7.25 0.5 -0.25 0.125 1.5 -2.5 3.5 1.0 2.0 3.0 4.0 5.0 6.0 -0.75 0.5 0.0625 0.001 -0.002 0.004 7.5"
    );
    assert_eq!(
        lines.next().unwrap(),
        "forged rejected: authentication failed"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
