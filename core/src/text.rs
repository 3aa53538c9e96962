//! Text in fixed-size, zero-padded UTF-8 fields: how the wire messages carry a reason or a
//! name without allocating.

/// `text` in `N` bytes, zero-padded, cut at a character boundary to fit.
pub fn padded<const N: usize>(text: &str) -> [u8; N] {
    let mut buf = [0u8; N];
    let mut end = text.len().min(N);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    buf[..end].copy_from_slice(&text.as_bytes()[..end]);
    buf
}

/// The text of a zero-padded field, up to its first zero; `None` when it is not UTF-8.
pub fn unpadded(bytes: &[u8]) -> Option<&str> {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    std::str::from_utf8(&bytes[..end]).ok()
}

/// [`unpadded`], invalid UTF-8 replaced.
pub fn unpadded_lossy(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_padded_text_is_cut_at_a_character_and_read_back() {
        let b: [u8; 4] = padded("aé€");
        assert_eq!(b, [b'a', 0xc3, 0xa9, 0], "€ (3 bytes) does not fit and is not split");
        assert_eq!(unpadded(&b), Some("aé"));
        let full: [u8; 3] = padded("abc");
        assert_eq!(unpadded_lossy(&full), "abc");
        assert_eq!(unpadded(&[0xff, 0]), None);
    }
}
