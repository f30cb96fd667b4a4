//! The host's share of a frame: which cache lines the driver maintains (only what the CPU
//! wrote, only what the DMA wrote) and the write-combine path's store-buffer drain.

use harrier_driver::dmabuf::{lines_spanned, CACHE_LINE};
use harrier_driver::os::{udmabuf, CacheMode, UdmaBuf};
use harrier_driver::{
    CacheLines, DeviceModel, Direction, DmaBuffer, DmaMemory, DriverError, Manifest, Platform,
};
use harrier_sim::record::{encode_frame, CornerRecord, DecodeError, EndOfFrame};
use harrier_sim::{decode_frame, Config};

use crate::helpers::*;

#[test]
fn a_frame_cleans_its_input_and_invalidates_only_the_bytes_s2mm_wrote() {
    let (w, h) = (96, 64);
    let (mut core, model) = one_core(fast(), &Config::new(w, h).with_threshold(1000));
    let out_bytes = Manifest::model(1).cores[0].output_bytes;
    let mut total = CacheLines::default();
    for seed in 0..4 {
        let rep = core.run_frame_report(&squares(w, h, seed)).unwrap();
        assert!(rep.s2mm_bytes > 0);
        total += rep.lines;
        if seed == 0 {
            // The first lend of the output covers what an earlier owner may have left.
            assert!(rep.lines.invalidated > lines_spanned(0, rep.s2mm_bytes));
            continue;
        }
        assert_eq!(
            rep.lines,
            CacheLines {
                cleaned: lines_spanned(0, (w * h) as usize),
                invalidated: lines_spanned(0, rep.s2mm_bytes),
            },
            "frame {seed}: the input's lines cleaned, the records' lines invalidated \
             ({} bytes of a {out_bytes}-byte buffer)",
            rep.s2mm_bytes
        );
    }
    assert_eq!(
        core.stats().lines,
        total,
        "the core's counters sum the frames'"
    );
    // The model tracks each line: a byte read before its invalidate, or written by the
    // device over a line the CPU dirtied, would be a violation.
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}

#[test]
fn a_buffer_maintains_only_the_lines_the_cpu_wrote_since_it_was_lent() {
    let model = DeviceModel::new(&Manifest::model(1));
    let mut buf = DmaBuffer::new(model.open_buffer("harrier-in0").unwrap());
    let size = buf.size();
    // Fresh: the whole buffer counts as dirty once.
    buf.lend_for_write(0, size).unwrap().reclaim(0).unwrap();
    let after_open = buf.lines();
    assert_eq!(
        after_open,
        CacheLines {
            cleaned: 0,
            invalidated: lines_spanned(0, size)
        }
    );
    // Nothing written since: lending again maintains nothing.
    buf.lend(0, size).unwrap().reclaim(0).unwrap();
    assert_eq!(buf.lines(), after_open);
    // 100 bytes written at 40: lines 1..5 (40..140) cleaned, whatever the range lent.
    buf.write(40, &[7; 100]).unwrap();
    buf.lend(0, 4096).unwrap().reclaim(0).unwrap();
    assert_eq!(buf.lines().since(after_open).cleaned, 4);
    assert_eq!(lines_spanned(40, 100), 4);
    // A device write of 65 bytes: 3 lines invalidated when it is reclaimed.
    let lease = buf.lend_for_write(0, 4096).unwrap();
    lease.reclaim(65).unwrap();
    assert_eq!(
        buf.lines().since(after_open),
        CacheLines {
            cleaned: 4,
            invalidated: 3
        }
    );
    assert_eq!(CACHE_LINE, 32);
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}

#[test]
fn the_write_combine_path_drains_the_l2_store_buffer_through_the_kernel() {
    let fs = FakeSys::new();
    let sys = fs.add_udmabuf("harrier-in0", 0x3F00_0000, 1 << 16, false);
    let info = udmabuf::find(&fs.sys(), "harrier-in0").unwrap();
    let u = UdmaBuf::open(info, &fs.dev(), CacheMode::Uncached).unwrap();
    assert!(
        !u.needs_maintenance(),
        "write-combined: no cache lines to keep"
    );
    let mut buf = DmaBuffer::new(Box::new(u));
    buf.write(64, &[1; 4096]).unwrap();
    buf.lend(64, 4096).unwrap().reclaim(0).unwrap();
    // dsb, then sync-for-device on the frame's last line: the kernel's outer_clean_range
    // ends in the L2C-310's Cache Sync, which drains its store buffer (as wmb() does).
    assert_eq!(
        read(sys.join("sync_offset")),
        (64 + 4096 - CACHE_LINE).to_string()
    );
    assert_eq!(read(sys.join("sync_size")), CACHE_LINE.to_string());
    assert_eq!(read(sys.join("sync_direction")), "1");
    assert_eq!(read(sys.join("sync_for_device")), "1");
    assert_eq!(buf.lines(), CacheLines::default());
    // A device write needs no drain: the CPU reads after a barrier only.
    std::fs::write(sys.join("sync_for_device"), "0").unwrap();
    std::fs::write(sys.join("sync_for_cpu"), "0").unwrap();
    buf.lend_for_write(0, 4096).unwrap().reclaim(512).unwrap();
    assert_eq!(read(sys.join("sync_for_device")), "0");
    assert_eq!(read(sys.join("sync_for_cpu")), "0");
}

/// A memory that cannot lend its bytes in place: `DmaMemory::read_in_place`'s default.
#[derive(Debug)]
struct Copying(Box<dyn DmaMemory>);

impl DmaMemory for Copying {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn phys_addr(&self) -> u64 {
        self.0.phys_addr()
    }
    fn size(&self) -> usize {
        self.0.size()
    }
    fn read(&self, offset: usize, out: &mut [u8]) -> harrier_driver::Result<()> {
        self.0.read(offset, out)
    }
    fn write(&mut self, offset: usize, data: &[u8]) -> harrier_driver::Result<()> {
        self.0.write(offset, data)
    }
    fn sync_for_device(
        &mut self,
        offset: usize,
        len: usize,
        dir: Direction,
    ) -> harrier_driver::Result<()> {
        self.0.sync_for_device(offset, len, dir)
    }
    fn sync_for_cpu(&mut self, offset: usize, len: usize) -> harrier_driver::Result<()> {
        self.0.sync_for_cpu(offset, len)
    }
}

#[test]
fn records_are_decoded_where_they_are_and_never_while_lent() {
    let corner = CornerRecord {
        x: 700,
        y: 300,
        dx: -128,
        dy: 128,
        score: 0xDEAD_BEEF,
    };
    let end = EndOfFrame {
        frame: 9,
        corners: 2,
        cycles: 1234,
        status: 0,
    };
    let frame = encode_frame(&[corner, corner], &end);
    let fs = FakeSys::new();
    fs.add_udmabuf("harrier-out0", 0x3F00_0000, 1 << 16, false);
    let info = udmabuf::find(&fs.sys(), "harrier-out0").unwrap();
    let model = DeviceModel::new(&Manifest::model(1));
    let mems: Vec<(&str, Box<dyn DmaMemory>, u64)> = vec![
        (
            "u-dma-buf, cached",
            Box::new(UdmaBuf::open(info.clone(), &fs.dev(), CacheMode::Cached).unwrap()),
            0,
        ),
        (
            "the model's DDR",
            model.open_buffer("harrier-out0").unwrap(),
            0,
        ),
        (
            "a memory that copies",
            Box::new(Copying(model.open_buffer("harrier-in0").unwrap())),
            frame.len() as u64,
        ),
    ];
    for (what, mem, copies) in mems {
        let mut buf = DmaBuffer::new(mem);
        buf.write(48, &frame).unwrap();
        let c0 = buf.copied();
        let got = buf.read_with(48, frame.len(), decode_frame).unwrap();
        assert_eq!(got.unwrap().corners, [corner, corner], "{what}");
        assert_eq!(buf.copied() - c0, copies, "{what}: bytes copied to decode");
        // A bad record is still an error.
        buf.write(48 + 16 + 15, &[0x42]).unwrap();
        assert!(
            matches!(
                buf.read_with(48, frame.len(), decode_frame).unwrap(),
                Err(DecodeError::Malformed {
                    index: 1,
                    kind: 0x42
                })
            ),
            "{what}"
        );
        let size = buf.size();
        assert!(matches!(
            buf.read_with(size - 8, 16, |b| b.len()),
            Err(DriverError::BufferTooSmall { .. })
        ));
        // Not while the device owns the range.
        let lent = buf.lend_range(0, 4096, Direction::FromDevice).unwrap();
        assert!(matches!(
            buf.read_with(48, 16, |b| b.len()),
            Err(DriverError::Queue { .. })
        ));
        buf.reclaim_range(lent, 0).unwrap();
        assert_eq!(buf.read_with(48, 16, |b| b.len()).unwrap(), 16);
    }
    // The write-combined mapping reads in place too (the same memory).
    let u = UdmaBuf::open(info, &fs.dev(), CacheMode::Uncached).unwrap();
    let mut seen = Vec::new();
    assert_eq!(
        u.read_in_place(48, 32, &mut |b| seen.extend_from_slice(b))
            .unwrap(),
        0
    );
    let mut written = frame[..32].to_vec();
    written[31] = 0x42;
    assert_eq!(seen, written, "what the cached mapping's last round wrote");
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}
