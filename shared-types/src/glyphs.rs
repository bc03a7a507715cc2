//! The 5×7 bitmap glyphs printed on the simulated arena's number stickers.
//!
//! Shared by the renderer (which paints them) and the detector's template classifier (which
//! compares number patches against them). Row 0 is the top; bit 4 of a row is the left column.

/// Glyph width in cells.
pub const GLYPH_W: usize = 5;
/// Glyph height in cells.
pub const GLYPH_H: usize = 7;

/// Glyph rows of a plate label (1–5 digits, 6 outpost "O", 7 sentry "S", 8 base "B"); `None` for
/// labels without a sticker.
pub fn glyph(label: u8) -> Option<[u8; GLYPH_H]> {
    Some(match label {
        1 => [
            0b00100, 0b01100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110,
        ],
        2 => [
            0b01110, 0b10001, 0b00001, 0b00010, 0b00100, 0b01000, 0b11111,
        ],
        3 => [
            0b11110, 0b00001, 0b00001, 0b01110, 0b00001, 0b00001, 0b11110,
        ],
        4 => [
            0b00010, 0b00110, 0b01010, 0b10010, 0b11111, 0b00010, 0b00010,
        ],
        5 => [
            0b11111, 0b10000, 0b11110, 0b00001, 0b00001, 0b10001, 0b01110,
        ],
        6 => [
            0b01110, 0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b01110,
        ],
        7 => [
            0b01111, 0b10000, 0b10000, 0b01110, 0b00001, 0b00001, 0b11110,
        ],
        8 => [
            0b11110, 0b10001, 0b10001, 0b11110, 0b10001, 0b10001, 0b11110,
        ],
        _ => return None,
    })
}

/// Whether the cell at column `col`, row `row` of a glyph is inked.
pub fn inked(rows: &[u8; GLYPH_H], col: usize, row: usize) -> bool {
    col < GLYPH_W && row < GLYPH_H && (rows[row] >> (GLYPH_W - 1 - col)) & 1 == 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_sticker_label_has_a_distinct_glyph() {
        let all: Vec<_> = (1..=8).map(|l| glyph(l).unwrap()).collect();
        for i in 0..all.len() {
            for j in i + 1..all.len() {
                assert_ne!(all[i], all[j], "labels {} and {}", i + 1, j + 1);
            }
        }
        assert!(glyph(0).is_none() && glyph(9).is_none());
    }

    #[test]
    fn inked_reads_the_left_column_from_the_high_bit() {
        let one = glyph(1).unwrap();
        assert!(inked(&one, 2, 0));
        assert!(!inked(&one, 0, 0));
        assert!(inked(&one, 1, 6) && inked(&one, 3, 6));
        assert!(!inked(&one, 5, 0));
    }
}
