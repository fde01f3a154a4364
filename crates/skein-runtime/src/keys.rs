//! The formation key: a file holding at least 16 bytes as hexadecimal text (for
//! example `openssl rand -hex 32 > formation.key`), shared by the formation's
//! members and nobody else.

use anyhow::{bail, Context, Result};
use std::path::Path;

/// Reads a key file: hexadecimal digits, surrounding whitespace ignored.
pub fn read_key_file(path: &Path) -> Result<Vec<u8>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read the formation key", path.display()))?;
    parse_hex_key(text.trim()).with_context(|| format!("{}: not a formation key", path.display()))
}

/// Hexadecimal text to bytes; at least `skein_wire::MIN_KEY_BYTES` of them.
pub fn parse_hex_key(text: &str) -> Result<Vec<u8>> {
    if !text.len().is_multiple_of(2) {
        bail!("odd number of hexadecimal digits ({})", text.len());
    }
    let key = (0..text.len())
        .step_by(2)
        .map(|i| {
            text.get(i..i + 2)
                .and_then(|d| u8::from_str_radix(d, 16).ok())
                .with_context(|| format!("not a hexadecimal digit pair at character {i}"))
        })
        .collect::<Result<Vec<u8>>>()?;
    if key.len() < skein_wire::MIN_KEY_BYTES {
        bail!(
            "{} bytes; a formation key needs at least {}",
            key.len(),
            skein_wire::MIN_KEY_BYTES
        );
    }
    Ok(key)
}

/// A fresh 32-byte key from the operating system's random source, as hex text.
pub fn generate_hex_key() -> Result<String> {
    use std::io::Read;
    let mut bytes = [0u8; 32];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .context("/dev/urandom: cannot draw a formation key")?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Writes a key file readable by its owner only.
pub fn write_key_file(path: &Path, hex: &str) -> Result<()> {
    use std::io::Write;
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let mut f = options
        .open(path)
        .with_context(|| format!("{}: cannot write the formation key", path.display()))?;
    writeln!(f, "{hex}").with_context(|| format!("{}: cannot write", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_round_trip_and_errors() {
        let hex = generate_hex_key().unwrap();
        assert_eq!(hex.len(), 64);
        let key = parse_hex_key(&hex).unwrap();
        assert_eq!(key.len(), 32);
        let e = parse_hex_key("00ff10").unwrap_err().to_string();
        assert!(e.contains("needs at least"), "{e}");
        assert!(parse_hex_key("abc")
            .unwrap_err()
            .to_string()
            .contains("odd"));
        let e = parse_hex_key(&"zz".repeat(16)).unwrap_err().to_string();
        assert!(e.contains("character 0"), "{e}");
        assert_eq!(parse_hex_key(&"0a".repeat(16)).unwrap(), vec![10u8; 16]);
    }
}
