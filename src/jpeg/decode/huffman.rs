//! The entropy-coded segment: Huffman tables as libjpeg derives them (`jdhuff.c`), the bit reader with
//! its byte stuffing and markers, and one block's coefficients.

use super::Failure;

/// Codes of up to this many bits are found in one lookup; longer ones by libjpeg's per-length search.
const FAST_BITS: u32 = 10;

/// A Huffman table ready for decoding.
pub(super) struct Table {
    /// Indexed by the next [`FAST_BITS`] bits: the code's length (0: longer than [`FAST_BITS`]) in
    /// the low byte, its symbol in the high one.
    fast: Box<[u16; 1 << FAST_BITS]>,
    /// Indexed as `fast`, for an AC table: a code and the value bits after it that both fit in
    /// [`FAST_BITS`] as `value << 16 | run << 8 | bits` (0: not so; the symbol is read the long way).
    fast_ac: Box<[i32; 1 << FAST_BITS]>,
    /// The largest code of each length (index 1–16), −1 where there is none; index 17 ends the search.
    max_code: [i32; 18],
    /// What to add to a code of each length to index `values`.
    offset: [i32; 17],
    values: Vec<u8>,
}

impl Table {
    /// The table of a DHT's 16 counts and its symbols; `dc` tables may hold symbols 0–15 only.
    ///
    /// # Errors
    /// Counts that describe more codes than their lengths hold, or a DC symbol over 15.
    pub(super) fn new(counts: &[u8; 16], values: &[u8], dc: bool) -> Result<Table, Failure> {
        if dc && values.iter().any(|&v| v > 15) {
            return Err(Failure::damaged("a DC Huffman table has a symbol over 15"));
        }
        let mut fast = Box::new([0u16; 1 << FAST_BITS]);
        let mut max_code = [-1i32; 18];
        let mut offset = [0i32; 17];
        let (mut code, mut index) = (0i32, 0usize);
        for length in 1..=16u32 {
            let count = usize::from(counts[length as usize - 1]);
            if count > 0 {
                offset[length as usize] = index as i32 - code;
                for &symbol in &values[index..index + count] {
                    if length <= FAST_BITS {
                        // Every FAST_BITS-bit prefix that starts with this code.
                        let shift = FAST_BITS - length;
                        let first = (code as usize) << shift;
                        let entry = u16::from(symbol) << 8 | length as u16;
                        fast[first..first + (1 << shift)].fill(entry);
                    }
                    code += 1;
                }
                index += count;
                max_code[length as usize] = code - 1;
            }
            // No code may be all ones (libjpeg refuses such a table too).
            if code >= 1 << length {
                return Err(Failure::damaged("a Huffman table has more codes than fit"));
            }
            code <<= 1;
        }
        max_code[17] = i32::MAX;
        let mut fast_ac = Box::new([0i32; 1 << FAST_BITS]);
        if !dc {
            for (prefix, slot) in fast_ac.iter_mut().enumerate() {
                let entry = fast[prefix];
                let (length, symbol) = (u32::from(entry & 0xFF), entry >> 8);
                let (run, size) = (i32::from(symbol >> 4), u32::from(symbol & 15));
                if length == 0 || size == 0 || length + size > FAST_BITS {
                    continue;
                }
                let raw = (prefix as i32 >> (FAST_BITS - length - size)) & ((1 << size) - 1);
                *slot = extend(raw, size) << 16 | run << 8 | (length + size) as i32;
            }
        }
        Ok(Table {
            fast,
            fast_ac,
            max_code,
            offset,
            values: values.to_vec(),
        })
    }
}

/// The bits of an entropy-coded segment, most significant first, with the stuffed zero after each
/// 0xFF removed. At a marker (or the end of the bytes) it feeds zero bits, as libjpeg does, and counts
/// them: a decode that used any is a truncated segment.
pub(super) struct Bits<'a> {
    data: &'a [u8],
    pos: usize,
    /// The buffered bits, left-aligned.
    buf: u64,
    /// How many bits of `buf` are buffered.
    count: u32,
    /// Whether a marker (or the end) was met; nothing more is read past it.
    at_marker: bool,
    /// How many zero bits were fed past it.
    fake: u32,
}

impl<'a> Bits<'a> {
    /// The bits of `data` from its start.
    pub(super) fn new(data: &'a [u8]) -> Bits<'a> {
        Bits {
            data,
            pos: 0,
            buf: 0,
            count: 0,
            at_marker: false,
            fake: 0,
        }
    }

    /// Where the reader stands in the bytes it was given (at the marker that ended it, once met).
    #[cfg(test)]
    pub(super) fn position(&self) -> usize {
        self.pos
    }

    /// Fills the buffer to at least 57 bits.
    #[inline(always)]
    fn refill(&mut self) {
        if self.count > 56 {
            return;
        }
        // Eight bytes without a 0xFF among them go in at once.
        if let Some(word) = self.data.get(self.pos..self.pos + 8) {
            let word = u64::from_be_bytes(word.try_into().unwrap());
            if !has_ff_byte(word) {
                let bytes = (64 - self.count) / 8;
                let taken = if bytes == 8 {
                    word
                } else {
                    word >> (64 - 8 * bytes)
                };
                self.buf |= taken << (64 - self.count - 8 * bytes);
                self.count += 8 * bytes;
                self.pos += bytes as usize;
                return;
            }
        }
        while self.count <= 56 {
            let byte = self.next_byte();
            self.buf |= u64::from(byte) << (56 - self.count);
            self.count += 8;
        }
    }

    /// The next data byte: a stuffed 0xFF 0x00 (after any 0xFF fill) is one 0xFF; a marker or the end
    /// gives zeros from then on.
    fn next_byte(&mut self) -> u8 {
        if !self.at_marker {
            match self.data.get(self.pos) {
                Some(&0xFF) => {
                    let mut next = self.pos + 1;
                    while self.data.get(next) == Some(&0xFF) {
                        next += 1;
                    }
                    if self.data.get(next) == Some(&0) {
                        self.pos = next + 1;
                        return 0xFF;
                    }
                    self.at_marker = true;
                }
                Some(&byte) => {
                    self.pos += 1;
                    return byte;
                }
                None => self.at_marker = true,
            }
        }
        self.fake += 8;
        0
    }

    /// Whether a decode so far used a zero bit fed past a marker or the end.
    pub(super) fn overran(&self) -> bool {
        self.count < self.fake
    }

    /// Drops the buffered bits (at a restart marker).
    pub(super) fn reset(&mut self) {
        self.buf = 0;
        self.count = 0;
        self.fake = 0;
        self.at_marker = false;
    }

    /// Moves past the restart marker `RSTn` that must come next, skipping any bytes before it as
    /// libjpeg does.
    ///
    /// # Errors
    /// Another marker, or none before the end.
    pub(super) fn restart(&mut self, n: u8) -> Result<(), Failure> {
        self.reset();
        let marker = 0xD0 + n;
        while self.pos + 1 < self.data.len() {
            if self.data[self.pos] == 0xFF && !matches!(self.data[self.pos + 1], 0 | 0xFF) {
                if self.data[self.pos + 1] == marker {
                    self.pos += 2;
                    return Ok(());
                }
                break;
            }
            self.pos += 1;
        }
        Err(Failure::damaged(format!(
            "restart marker RST{n} missing in the entropy-coded data"
        )))
    }

    #[inline(always)]
    fn consume(&mut self, n: u32) {
        self.buf <<= n;
        self.count -= n;
    }

    /// The next `n` (1–16) bits as a number.
    #[inline(always)]
    fn take(&mut self, n: u32) -> i32 {
        let v = (self.buf >> (64 - n)) as i32;
        self.consume(n);
        v
    }

    /// The next symbol of `table`.
    ///
    /// # Errors
    /// Bits that are no code of the table.
    #[inline(always)]
    fn symbol(&mut self, table: &Table) -> Result<u8, Failure> {
        self.refill();
        let entry = table.fast[(self.buf >> (64 - FAST_BITS)) as usize];
        let length = u32::from(entry & 0xFF);
        if length != 0 {
            self.consume(length);
            return Ok((entry >> 8) as u8);
        }
        let mut length = FAST_BITS + 1;
        let mut code = (self.buf >> (64 - length)) as i32;
        while code > table.max_code[length as usize] {
            length += 1;
            code = (self.buf >> (64 - length)) as i32;
        }
        if length > 16 {
            return Err(Failure::damaged("a bit sequence that is no Huffman code"));
        }
        self.consume(length);
        let index = code + table.offset[length as usize];
        Ok(table.values[index as usize])
    }

    /// The next `size` bits as a signed coefficient value (the standard's EXTEND).
    #[inline(always)]
    fn value(&mut self, size: u32) -> i32 {
        if size == 0 {
            return 0;
        }
        // `symbol` left at least 41 bits, more than any value's 15.
        let v = self.take(size);
        extend(v, size)
    }

    /// One block's coefficients into `coef` (natural order; all zero on entry), its DC difference added
    /// to `dc` first. Returns whether any AC coefficient is not zero.
    ///
    /// # Errors
    /// Bits that are no code of the tables.
    #[inline(always)]
    pub(super) fn block(
        &mut self,
        coef: &mut [i16; 64],
        dc: &mut i32,
        dc_table: &Table,
        ac_table: &Table,
    ) -> Result<bool, Failure> {
        let size = u32::from(self.symbol(dc_table)?);
        *dc = dc.wrapping_add(self.value(size));
        coef[0] = *dc as i16;
        let mut any_ac = false;
        let mut k = 1usize;
        while k < 64 {
            self.refill();
            let packed = ac_table.fast_ac[(self.buf >> (64 - FAST_BITS)) as usize];
            if packed != 0 {
                k += (packed >> 8 & 0xFF) as usize;
                coef[usize::from(NATURAL[k]) & 63] = (packed >> 16) as i16;
                self.consume((packed & 0xFF) as u32);
                any_ac = true;
                k += 1;
                continue;
            }
            let rs = self.symbol(ac_table)?;
            let (run, size) = (usize::from(rs >> 4), u32::from(rs & 15));
            if size == 0 {
                if run != 15 {
                    break;
                }
                k += 16;
                continue;
            }
            k += run;
            coef[usize::from(NATURAL[k]) & 63] = self.value(size) as i16;
            any_ac = true;
            k += 1;
        }
        Ok(any_ac)
    }
}

/// Zigzag position to natural index, with libjpeg's 16 extra entries: a run that ends past the block
/// (position 78 at most) lands on the last coefficient, as there.
const NATURAL: [u8; 80] = {
    let mut n = [63u8; 80];
    let mut i = 0;
    while i < 64 {
        n[i] = super::super::tables::ZIGZAG[i] as u8;
        i += 1;
    }
    n
};

/// The signed value of `size` bits `v` (the standard's EXTEND): the upper half of the range as is,
/// the lower half below zero.
#[inline(always)]
fn extend(v: i32, size: u32) -> i32 {
    if v < 1 << (size - 1) {
        v - (1 << size) + 1
    } else {
        v
    }
}

/// Whether any byte of `word` is 0xFF.
#[inline(always)]
fn has_ff_byte(word: u64) -> bool {
    let inverted = !word;
    (inverted.wrapping_sub(0x0101_0101_0101_0101) & !inverted & 0x8080_8080_8080_8080) != 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_ff_byte_is_found_wherever_it_is() {
        assert!(!has_ff_byte(0x0102_0304_0506_0708));
        assert!(!has_ff_byte(0xFEFE_FEFE_7F7F_8080));
        for i in 0..8 {
            assert!(has_ff_byte(0xFFu64 << (8 * i)));
            assert!(has_ff_byte((0xFFu64 << (8 * i)) | 0x0101_0101_0101_0101));
        }
    }

    #[test]
    fn stuffed_bytes_read_as_ff_and_a_marker_ends_the_data() {
        let mut bits = Bits::new(&[0xFF, 0x00, 0xA5, 0xFF, 0xD9]);
        bits.refill();
        assert_eq!(bits.take(8), 0xFF);
        assert_eq!(bits.take(8), 0xA5);
        assert!(!bits.overran());
        assert_eq!(bits.take(1), 0);
        assert!(bits.overran());
        assert_eq!(bits.position(), 3, "the reader stops at the marker");
    }

    #[test]
    fn codes_of_every_length_decode_to_their_symbols() {
        // One code of each length 1–16: 0, 10, 110, … as the standard assigns them.
        let values: Vec<u8> = (0..16).collect();
        let table = Table::new(&[1; 16], &values, false).unwrap();
        for (symbol, length) in (0..16u8).zip(1..=16u32) {
            let code: u64 = (1 << length) - 2;
            let word = (code << (64 - length)).to_be_bytes();
            // 0xFF bytes would be markers: stuff them as an encoder would.
            let mut data = Vec::new();
            for b in word {
                data.push(b);
                if b == 0xFF {
                    data.push(0);
                }
            }
            let mut bits = Bits::new(&data);
            assert_eq!(bits.symbol(&table).unwrap(), symbol, "length {length}");
        }
    }

    #[test]
    fn a_table_with_too_many_codes_is_refused() {
        let mut counts = [0u8; 16];
        counts[0] = 2;
        assert!(
            Table::new(&counts, &[0, 1], false).is_err(),
            "an all-ones code"
        );
        assert!(Table::new(&[1; 16], &[16; 16], true).is_err());
    }
}
