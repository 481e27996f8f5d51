//! Length prefixes checked before the mcap crate parses a record. Its parser
//! (binrw) reserves a string's or byte field's claimed length before reading
//! it: a record of a few bytes claiming a 4 GiB string makes it ask for
//! 4 GiB (found by the fuzz target `fuzz/fuzz_targets/recording.rs`). Every
//! prefix of the records it parses for us is checked here against the bytes
//! the record holds, so that no allocation follows a record's lie.

use mcap::records::op;
use std::io::{Read, Seek, SeekFrom};

/// A cursor over one record's bytes.
struct Fields<'a> {
    data: &'a [u8],
    at: usize,
}

impl Fields<'_> {
    fn skip(&mut self, n: usize) -> Option<()> {
        self.at = self.at.checked_add(n).filter(|&e| e <= self.data.len())?;
        Some(())
    }

    fn u32(&mut self) -> Option<usize> {
        let b = self.data.get(self.at..self.at + 4)?;
        self.at += 4;
        Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
    }

    /// A string or byte field: a u32 length, then that many bytes.
    fn prefixed(&mut self) -> Option<()> {
        let n = self.u32()?;
        self.skip(n)
    }

    /// A byte field with a u64 length.
    fn prefixed64(&mut self) -> Option<()> {
        let b = self.data.get(self.at..self.at + 8)?;
        self.at += 8;
        let n = usize::try_from(u64::from_le_bytes(b.try_into().ok()?)).ok()?;
        self.skip(n)
    }

    /// A map of strings to strings: a u32 byte length, then pairs.
    fn string_map(&mut self) -> Option<()> {
        let n = self.u32()?;
        let end = self.at.checked_add(n).filter(|&e| e <= self.data.len())?;
        while self.at < end {
            self.prefixed()?;
            self.prefixed()?;
        }
        Some(())
    }
}

/// Whether every length inside a record with this opcode fits the record's
/// `data`. Records whose fields are all of fixed size pass.
pub fn lengths_fit(opcode: u8, data: &[u8]) -> bool {
    let mut f = Fields { data, at: 0 };
    let fits = match opcode {
        // profile, library.
        op::HEADER => (|| {
            f.prefixed()?;
            f.prefixed()
        })(),
        // times, uncompressed size and CRC; compression; records.
        op::CHUNK => (|| {
            f.skip(28)?;
            f.prefixed()?;
            f.prefixed64()
        })(),
        // channel; (time, offset) pairs.
        op::MESSAGE_INDEX => (|| {
            f.skip(2)?;
            f.prefixed()
        })(),
        // times; name, media type; data; CRC.
        op::ATTACHMENT => (|| {
            f.skip(16)?;
            f.prefixed()?;
            f.prefixed()?;
            f.prefixed64()?;
            f.skip(4)
        })(),
        // id; name, encoding, data.
        op::SCHEMA => (|| {
            f.skip(2)?;
            f.prefixed()?;
            f.prefixed()?;
            f.prefixed()
        })(),
        // id, schema id; topic, message encoding, metadata.
        op::CHANNEL => (|| {
            f.skip(4)?;
            f.prefixed()?;
            f.prefixed()?;
            f.string_map()
        })(),
        // times, offset, length; message index offsets; index length;
        // compression; sizes.
        op::CHUNK_INDEX => (|| {
            f.skip(32)?;
            f.prefixed()?;
            f.skip(8)?;
            f.prefixed()?;
            f.skip(16)
        })(),
        // counts and times; message counts by channel.
        op::STATISTICS => (|| {
            f.skip(8 + 2 + 4 * 4 + 16)?;
            f.prefixed()
        })(),
        // offset, length; name.
        op::METADATA_INDEX => (|| {
            f.skip(16)?;
            f.prefixed()
        })(),
        // offset, length, times, data size; name, media type.
        op::ATTACHMENT_INDEX => (|| {
            f.skip(40)?;
            f.prefixed()?;
            f.prefixed()
        })(),
        // name; metadata.
        op::METADATA => (|| {
            f.prefixed()?;
            f.string_map()
        })(),
        _ => Some(()),
    };
    fits.is_some()
}

/// Whether the records of `bytes` (a whole file when `whole_file`, else a
/// run of records) keep inside their bounds where the mcap crate's linear
/// reader trusts them: the records of a chunk stored without compression
/// must lie inside the chunk (the crate subtracts their lengths from what
/// the chunk has left without checking, found by the fuzz target). Records
/// cut short at the end pass: the reader reports the truncation itself.
pub fn records_fit(bytes: &[u8], whole_file: bool) -> Result<(), String> {
    let mut at = if whole_file { mcap::MAGIC.len() } else { 0 };
    while at + 9 <= bytes.len() {
        let opcode = bytes[at];
        let n = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().expect("8 bytes"));
        let end = usize::try_from(n).ok().and_then(|n| (at + 9).checked_add(n));
        // A record cut short: what there is of it (a chunk's records are
        // read as they come when its CRC is not checked).
        let body = &bytes[at + 9..end.unwrap_or(usize::MAX).min(bytes.len())];
        if opcode == op::FOOTER {
            return Ok(());
        }
        if opcode == op::CHUNK && !uncompressed_chunk_fits(body) {
            return Err(format!("the chunk at byte {at} holds records that overrun it"));
        }
        match end {
            Some(e) if e <= bytes.len() => at = e,
            _ => return Ok(()),
        }
    }
    Ok(())
}

/// A chunk's records, when stored without compression, each inside the
/// records' declared length; `body` may be cut short, and a record the cut
/// runs through is not judged.
fn uncompressed_chunk_fits(body: &[u8]) -> bool {
    let mut f = Fields { data: body, at: 0 };
    let header = (|| {
        f.skip(28)?;
        let compression = f.u32()?;
        f.skip(compression)?;
        let len = u64::from_le_bytes(f.data.get(f.at..f.at + 8)?.try_into().ok()?);
        Some((compression, len, f.at + 8))
    })();
    let Some((compression, declared, start)) = header else { return true };
    if compression != 0 {
        return true;
    }
    let records = &body[start.min(body.len())..];
    let mut at: u64 = 0;
    while at < declared {
        let i = at as usize;
        let Some(len) = records.get(i + 1..i + 9) else { return true };
        let n = u64::from_le_bytes(len.try_into().expect("8 bytes"));
        match at.checked_add(9).and_then(|e| e.checked_add(n)) {
            Some(e) if e <= declared => at = e,
            _ => return false,
        }
    }
    true
}

/// The footer and magic at a file's end: 1 + 8 + 20 bytes, then 8.
const FOOTER_AND_MAGIC: u64 = 37;

/// Whether every record of the file's summary section (the part the mcap
/// crate's summary reader parses) passes [`lengths_fit`]; false also for a
/// file whose footer or summary does not hold together (it is then read
/// from the start, record by record).
pub fn summary_fits(file: &mut (impl Read + Seek), size: u64, limit: usize) -> bool {
    (|| {
        let footer_at = size.checked_sub(FOOTER_AND_MAGIC)?;
        file.seek(SeekFrom::Start(footer_at)).ok()?;
        let mut tail = [0u8; FOOTER_AND_MAGIC as usize];
        file.read_exact(&mut tail).ok()?;
        if tail[0] != op::FOOTER || tail[29..] != *mcap::MAGIC {
            return None;
        }
        let start = u64::from_le_bytes(tail[9..17].try_into().ok()?);
        if start == 0 {
            return Some(());
        }
        let len = usize::try_from(footer_at.checked_sub(start)?).ok().filter(|&l| l <= limit)?;
        let mut section = vec![0u8; len];
        file.seek(SeekFrom::Start(start)).ok()?;
        file.read_exact(&mut section).ok()?;
        let mut at = 0;
        while at < section.len() {
            let opcode = *section.get(at)?;
            let n = usize::try_from(u64::from_le_bytes(section.get(at + 1..at + 9)?.try_into().ok()?)).ok()?;
            let body = section.get(at + 9..(at + 9).checked_add(n)?)?;
            lengths_fit(opcode, body).then_some(())?;
            at += 9 + n;
        }
        Some(())
    })()
    .is_some()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_schema_claiming_more_than_it_holds_is_caught() {
        let mut rec = vec![1, 0];
        for s in [&b"name"[..], b"protobuf", b"\x01\x02"] {
            rec.extend((s.len() as u32).to_le_bytes());
            rec.extend(s);
        }
        assert!(lengths_fit(op::SCHEMA, &rec));
        let mut lying = rec.clone();
        lying[2..6].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(!lengths_fit(op::SCHEMA, &lying));
        assert!(!lengths_fit(op::SCHEMA, &rec[..rec.len() - 1]));
        assert!(!lengths_fit(op::CHANNEL, &[0; 5]));
        assert!(!lengths_fit(op::HEADER, &[255, 255, 255, 255]), "a header whose profile claims 4 GiB");
        assert!(lengths_fit(op::FOOTER, &[0; 20]), "fixed size");
    }
}
