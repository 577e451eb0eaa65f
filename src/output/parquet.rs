//! Parquet files: written to a temporary file beside the target and
//! renamed into place, so a reader (or a resumed sweep) never sees half a
//! file; key/value metadata records what wrote them.

use std::cell::RefCell;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use polars::prelude::*;
use polars_parquet::parquet::CowBuffer;
use polars_parquet::parquet::compression::Compression;
use polars_parquet::parquet::page::{CompressedDictPage, DataPageHeader};
use polars_parquet::parquet::schema::types::PhysicalType;
use polars_parquet::write as pq;
use rayon::prelude::*;

use super::OutputError;
use super::atomic::{Staged, stage, stage_aside};
use super::pages::column_pages;
use crate::model::linear::LinearModel;
use crate::simulation::TraceSample;

/// Write `df` to `path` atomically (temporary file, fsync, rename), with
/// `metadata` as Parquet key/value metadata.
pub fn write_atomic(
    path: &Path,
    df: &mut DataFrame,
    metadata: &[(String, String)],
) -> Result<(), OutputError> {
    stage(path, |file, tmp| {
        write_buffered(file, tmp, path, df, metadata)
    })?
    .commit()
}

/// [`write_atomic`] up to the rename, with the sync going on aside
/// ([`stage_aside`]): for a table that is committed later, beside others.
pub fn stage_table(
    path: &Path,
    df: &mut DataFrame,
    metadata: &[(String, String)],
) -> Result<Staged, OutputError> {
    stage_aside(path, |file, tmp| {
        write_buffered(file, tmp, path, df, metadata)
    })
}

fn write_buffered(
    file: &mut File,
    tmp: &Path,
    path: &Path,
    df: &mut DataFrame,
    metadata: &[(String, String)],
) -> Result<(), OutputError> {
    // The encoder writes a page at a time in small pieces: buffer them, or
    // a part costs thousands of system calls. Not much more than a page or
    // two, though: every fresh page of buffer is a page fault.
    let mut writer = BufWriter::with_capacity(64 << 10, file);
    encode(&mut writer, df, metadata).map_err(|e| OutputError::table(path, e))?;
    writer.flush().map_err(|e| OutputError::io(tmp, e))
}

/// Write `df` as a Parquet file of one row group, with `metadata` after
/// the Arrow schema in the key/value metadata.
///
/// polars' `ParquetWriter` asks of every float column whether a dictionary
/// would pay, by a HyperLogLog estimate of its distinct values that costs
/// some 50 µs a column whatever its length: a fixed 5 ms of CPU for a
/// sweep's three tables, and seconds over the thousand parts of a million
/// runs. Floats here are figures and parameters, distinct per run or
/// constant (which zstd takes care of), so they are written plain; other
/// columns keep polars' choice. Columns are encoded and compressed side by
/// side and written in order, so the bytes do not depend on threads.
fn encode(
    out: &mut impl Write,
    df: &mut DataFrame,
    metadata: &[(String, String)],
) -> PolarsResult<()> {
    df.rechunk_mut_par();
    let schema = df.schema().to_arrow(CompatLevel::newest());
    let parquet_schema = pq::to_parquet_schema(&schema)?;
    let options = pq::WriteOptions {
        statistics: pq::StatisticsOptions::default(),
        version: pq::Version::V1,
        // What the column chunks declare; `compress_page` chooses the level
        // (or raw blocks).
        compression: pq::CompressionOptions::Zstd(None),
        data_page_size: None,
    };
    let encodings: Vec<Vec<pq::Encoding>> = schema
        .iter_values()
        .map(|field| match field.dtype {
            ArrowDataType::Float64 | ArrowDataType::Float32 => vec![pq::Encoding::Plain],
            ref dtype => pq::get_dtype_encoding(dtype),
        })
        .collect();
    let rows = df.height();
    let arrays: Vec<ArrayRef> = match df.iter_chunks(CompatLevel::newest(), false).next() {
        Some(batch) => batch.into_arrays(),
        None => Vec::new(),
    };
    let compress = |pages: Vec<pq::Page>| {
        pages
            .into_iter()
            .map(compress_page)
            .collect::<PolarsResult<Vec<pq::CompressedPage>>>()
    };
    let columns: Vec<Vec<Vec<pq::CompressedPage>>> = arrays
        .par_iter()
        .zip(parquet_schema.fields())
        .zip(&encodings)
        .map(|((array, field), encoding)| {
            column_pages(array.as_ref(), field, options, encoding)?
                .into_iter()
                .map(compress)
                .collect()
        })
        .collect::<PolarsResult<_>>()?;
    let mut writer =
        pq::FileWriter::new_with_parquet_schema(out, schema.clone(), parquet_schema, options);
    if rows > 0 {
        let leaves = columns.iter().flatten().map(|pages| {
            Ok(pq::DynStreamingIterator::new(
                pq::fallible_streaming_iterator::convert(pages.iter().map(Ok)),
            ))
        });
        writer.write(rows as u64, pq::DynIter::new(leaves))?;
    }
    let mut kv = vec![pq::schema_to_metadata_key(&schema)];
    kv.extend(metadata.iter().map(|(key, value)| pq::KeyValue {
        key: key.clone(),
        value: Some(value.clone()),
    }));
    writer.end(Some(kv))?;
    Ok(())
}

/// zstd's level for the pages it compresses: a negative one, which still
/// looks for repeats but leaves literals as they are. A constant column,
/// such as a parameter the sweep does not vary, shrinks to a few bytes.
const ZSTD_LEVEL: i32 = -1;

/// A page compressed with zstd, or stored in a zstd frame of raw blocks
/// when it is a page of doubles of 2 KiB or more that does not shrink
/// ([`shrinks`]): a page of figures is a thousand distinct doubles, which
/// zstd at [`ZSTD_LEVEL`] stores as they are anyway, after looking for
/// matches at some 1.7 GB/s (`zstd -b --fast=1` on a page of
/// `final_speed_mps`) and some 40 k instructions of set-up a page; a raw
/// block is a copy. Either frame carries a checksum of its content, and
/// compressed pages use one zstd context per thread.
/// - The checksum is what makes a torn page an error when it is read: zstd
///   verifies it, while bytes stored as they are would decode to wrong
///   values without complaint.
/// - `pq::compress` creates and frees a context per page, and with it
///   allocates and clears its tables afresh, a third of the cost of a
///   small table's page.
fn compress_page(page: pq::Page) -> PolarsResult<pq::CompressedPage> {
    thread_local! {
        static CONTEXT: RefCell<Option<zstd::bulk::Compressor<'static>>> =
            const { RefCell::new(None) };
    }
    let compress = |input: &[u8]| -> std::io::Result<Vec<u8>> {
        CONTEXT.with_borrow_mut(|context| match context {
            Some(c) => c.compress(input),
            None => {
                let mut c = zstd::bulk::Compressor::new(ZSTD_LEVEL)?;
                c.set_parameter(zstd::stream::raw::CParameter::ChecksumFlag(true))?;
                context.insert(c).compress(input)
            }
        })
    };
    let io = |e: std::io::Error| PolarsError::ComputeError(format!("zstd: {e}").into());
    Ok(match page {
        pq::Page::Data(page) => {
            let data = page.buffer();
            // A V2 page keeps its levels uncompressed, ahead of the values.
            let levels = match page.header() {
                DataPageHeader::V1(_) => 0,
                DataPageHeader::V2(h) => {
                    (h.repetition_levels_byte_length + h.definition_levels_byte_length) as usize
                }
            };
            let doubles = page.descriptor.primitive_type.physical_type == PhysicalType::Double;
            let body = &data[levels..];
            let values = if doubles && body.len() >= SMALL_PAGE_BYTES && !shrinks(body) {
                raw_frame(body)
            } else {
                compress(body).map_err(io)?
            };
            let out = if levels == 0 {
                values
            } else {
                [&data[..levels], &values[..]].concat()
            };
            let rows = page.num_rows.expect("pages being written know their rows");
            pq::CompressedPage::Data(pq::CompressedDataPage::new(
                page.header().clone(),
                CowBuffer::Owned(out),
                Compression::Zstd,
                data.len(),
                page.descriptor.clone(),
                rows,
            ))
        }
        pq::Page::Dict(page) => {
            let out = compress(&page.buffer).map_err(io)?;
            pq::CompressedPage::Dict(CompressedDictPage::new(
                CowBuffer::Owned(out),
                Compression::Zstd,
                page.buffer.len(),
                page.num_values,
                page.is_sorted,
            ))
        }
    })
}

/// Pages of doubles smaller than this always go to zstd: the tables of
/// small sweeps, whose columns of minima and maxima repeat values far
/// apart, which [`shrinks`] does not look for (a third of such a page).
const SMALL_PAGE_BYTES: usize = 2 << 10;

/// Values at the start of a page of doubles that [`shrinks`] looks at for
/// a grid axis: a grid axis is one from the start.
const SAMPLE_VALUES: usize = 128;

/// Whether zstd at [`ZSTD_LEVEL`] would shrink a page of plain doubles
/// (after any definition levels): whether one value in sixteen repeats
/// the high half of the one before (a constant stretch, or figures that
/// barely change along a grid axis: matches of four bytes and more), or
/// continues an arithmetic progression (a grid axis: the repeating bit
/// patterns of its steps). Figures that differ from run to run do
/// neither, and zstd stores them as they are.
fn shrinks(page: &[u8]) -> bool {
    // The values end the page; any levels come first.
    let values: Vec<u64> = page[page.len() % 8..]
        .chunks_exact(8)
        .map(|w| u64::from_le_bytes(w.try_into().expect("eight bytes")))
        .collect();
    let enough = |count: usize, of: usize| count * 16 >= of.max(1);
    let high_half_repeats = values
        .windows(2)
        .filter(|w| w[0] >> 32 == w[1] >> 32)
        .count();
    if enough(high_half_repeats, values.len()) {
        return true;
    }
    let sample = &values[..values.len().min(SAMPLE_VALUES)];
    let progressions = sample
        .windows(3)
        .filter(|w| {
            let [a, b, c] = [w[0], w[1], w[2]].map(f64::from_bits);
            let (step, before) = (c - b, b - a);
            step != 0.0 && (step - before).abs() <= 1e-9 * step.abs()
        })
        .count();
    enough(progressions, sample.len())
}

/// The largest block of a zstd frame (RFC 8878, 3.1.1.2.4).
const ZSTD_MAX_BLOCK: usize = 128 << 10;

/// `content` as a single-segment zstd frame (RFC 8878) of raw blocks, with
/// its content size and checksum: what any zstd decoder reads back as
/// `content`, verifying the checksum.
fn raw_frame(content: &[u8]) -> Vec<u8> {
    let blocks = content.len().div_ceil(ZSTD_MAX_BLOCK).max(1);
    let mut frame = Vec::with_capacity(content.len() + 3 * blocks + 17);
    frame.extend_from_slice(&0xFD2F_B528u32.to_le_bytes());
    // Frame header descriptor: the content size field's width (bits 7-6),
    // single segment (bit 5, so no window descriptor), checksum (bit 2).
    let size = content.len() as u64;
    let (flag, bytes, field) = match size {
        0..=255 => (0u8, 1, size),
        256..=65_791 => (1, 2, size - 256),
        65_792..=0xFFFF_FFFF => (2, 4, size),
        _ => (3, 8, size),
    };
    frame.push(flag << 6 | 1 << 5 | 1 << 2);
    frame.extend_from_slice(&field.to_le_bytes()[..bytes]);
    let mut chunks = content.chunks(ZSTD_MAX_BLOCK).peekable();
    if chunks.peek().is_none() {
        // An empty content is one empty last block.
        frame.extend_from_slice(&[1, 0, 0]);
    }
    while let Some(chunk) = chunks.next() {
        let last = u32::from(chunks.peek().is_none());
        // Block header: last block (bit 0), type raw (bits 2-1 zero), size.
        let header = (chunk.len() as u32) << 3 | last;
        frame.extend_from_slice(&header.to_le_bytes()[..3]);
        frame.extend_from_slice(chunk);
    }
    let checksum = xxhash_rust::xxh64::xxh64(content, 0) as u32;
    frame.extend_from_slice(&checksum.to_le_bytes());
    frame
}

/// Read a Parquet file.
pub fn read(path: &Path) -> Result<DataFrame, OutputError> {
    let file = File::open(path).map_err(|e| OutputError::io(path, e))?;
    ParquetReader::new(file)
        .finish()
        .map_err(|e| OutputError::table(path, e))
}

fn column(name: &str, values: Vec<f64>) -> Column {
    super::owned_column(name.into(), values)
}

/// A run's time series as a table: `t`, MODEL.md's eight states and the
/// signals of METRICS.md (the column names of the reference traces).
pub fn trace_frame(samples: &[TraceSample]) -> Result<DataFrame, PolarsError> {
    let get = |f: &dyn Fn(&TraceSample) -> f64| samples.iter().map(f).collect::<Vec<f64>>();
    let state_names = [
        "theta_m", "omega_m", "theta_s", "omega_s", "theta_t", "omega_t", "x", "v",
    ];
    let mut cols = vec![column("t", get(&|s| s.t_s))];
    for (k, name) in state_names.iter().enumerate() {
        cols.push(column(name, get(&|s| s.state[k])));
    }
    cols.push(column("clutch_defl", get(&|s| s.clutch_defl)));
    cols.push(column("axle_defl", get(&|s| s.axle_defl)));
    cols.push(column("engine_osc", get(&|s| s.engine_osc)));
    cols.push(column("accel", get(&|s| s.accel)));
    DataFrame::new(samples.len(), cols)
}

/// Frequencies log-spaced from `lo_hz` to `hi_hz`, both included.
pub fn log_frequencies(lo_hz: f64, hi_hz: f64, count: usize) -> Vec<f64> {
    let (a, b) = (lo_hz.ln(), hi_hz.ln());
    (0..count)
        .map(|i| {
            if i + 1 == count {
                hi_hz
            } else {
                (a + (b - a) * i as f64 / (count - 1).max(1) as f64).exp()
            }
        })
        .collect()
}

/// The frequency responses per N·m of engine torque: gain and phase (deg)
/// of clutch deflection, axle deflection and vehicle speed.
pub fn frf_frame(model: &LinearModel, freqs_hz: &[f64]) -> Result<DataFrame, PolarsError> {
    let responses: Vec<_> = freqs_hz.iter().map(|&f| model.response(f)).collect();
    let gain = |f: &dyn Fn(&crate::model::linear::Response) -> nalgebra::Complex<f64>| {
        responses.iter().map(|r| f(r).norm()).collect::<Vec<f64>>()
    };
    let phase = |f: &dyn Fn(&crate::model::linear::Response) -> nalgebra::Complex<f64>| {
        responses
            .iter()
            .map(|r| f(r).arg().to_degrees())
            .collect::<Vec<f64>>()
    };
    let cols = vec![
        column("frequency_hz", freqs_hz.to_vec()),
        column("clutch_defl_gain_rad_per_nm", gain(&|r| r.clutch_defl)),
        column("clutch_defl_phase_deg", phase(&|r| r.clutch_defl)),
        column("axle_defl_gain_rad_per_nm", gain(&|r| r.axle_defl)),
        column("axle_defl_phase_deg", phase(&|r| r.axle_defl)),
        column("vehicle_speed_gain_mps_per_nm", gain(&|r| r.vehicle_speed)),
        column("vehicle_speed_phase_deg", phase(&|r| r.vehicle_speed)),
    ];
    DataFrame::new(freqs_hz.len(), cols)
}

/// Build and write a table in one go, naming the file in any error.
pub fn write_frame(
    path: &Path,
    frame: Result<DataFrame, PolarsError>,
    metadata: &[(String, String)],
) -> Result<(), OutputError> {
    let mut df = frame.map_err(|e| OutputError::table(path, e))?;
    write_atomic(path, &mut df, metadata)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bytes that look like nothing in particular, the same every run.
    fn noise(len: usize) -> Vec<u8> {
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        (0..len)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                x as u8
            })
            .collect()
    }

    #[test]
    fn raw_frames_decode_to_their_content_with_zstd() {
        // Each width of the content size field, and several blocks.
        for len in [0, 1, 255, 256, 8_000, 65_791, 65_792, 300_000] {
            let content = noise(len);
            let frame = raw_frame(&content);
            let decoded = zstd::bulk::decompress(&frame, len.max(1)).unwrap();
            assert_eq!(decoded, content, "{len} bytes");
            let size = zstd::zstd_safe::get_frame_content_size(&frame)
                .ok()
                .flatten();
            assert_eq!(size, Some(len as u64));
        }
    }

    #[test]
    fn a_raw_frame_with_a_changed_byte_does_not_decode() {
        let content = noise(8_000);
        let mut frame = raw_frame(&content);
        frame[4_000] ^= 1;
        assert!(zstd::bulk::decompress(&frame, content.len()).is_err());
    }

    #[test]
    fn pages_of_doubles_count_as_shrinking_exactly_when_zstd_shrinks_them() {
        let page = |values: &[f64]| -> Vec<u8> {
            // Definition levels of a V1 page come first: 6 bytes here.
            let mut page = vec![2, 0, 0, 0, 7, 1];
            page.extend(values.iter().flat_map(|v| v.to_le_bytes()));
            page
        };
        let distinct: Vec<f64> = (0..1000).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut some_failed = distinct.clone();
        some_failed[10..20].fill(f64::NAN);
        let mut half_constant = distinct.clone();
        half_constant[..500].fill(2.0);
        let cases: [(&str, Vec<f64>, bool); 8] = [
            ("distinct", distinct, false),
            ("a few NaN among distinct", some_failed, false),
            ("half constant", half_constant, true),
            ("constant", vec![1.5; 1000], true),
            ("NaN", vec![f64::NAN; 1000], true),
            (
                "grid axis",
                (0..1000).map(|i| 20.0 + 180.0 * i as f64 / 999.0).collect(),
                true,
            ),
            (
                "barely changing",
                (0..1000)
                    .map(|i| 2.4739620612 + 1.6e-8 * i as f64)
                    .collect(),
                true,
            ),
            (
                "changing by a percent",
                (0..1000)
                    .map(|i| 1.0 + 0.01 * i as f64 + 1e-4 * (i as f64).sin())
                    .collect(),
                false,
            ),
        ];
        for (what, values, shrinking) in cases {
            let body = page(&values);
            assert_eq!(shrinks(&body), shrinking, "{what}");
            // The decision agrees with zstd: what counts as shrinking
            // loses a tenth or more, the rest under a hundredth.
            let zstd = zstd::bulk::compress(&body, ZSTD_LEVEL).unwrap();
            let saved = 1.0 - zstd.len() as f64 / body.len() as f64;
            assert_eq!(saved > 0.1, shrinking, "{what}: zstd saves {saved}");
            assert!(shrinking || saved < 0.01, "{what}: zstd saves {saved}");
        }
        assert!(!shrinks(&[]));
    }

    #[test]
    fn tables_of_distinct_and_constant_doubles_read_back_the_same() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.parquet");
        let distinct: Vec<f64> = (0..5000).map(|i| (i as f64).sqrt()).collect();
        let mut df = DataFrame::new(
            5000,
            vec![
                column("distinct", distinct.clone()),
                column("constant", vec![3.25; 5000]),
            ],
        )
        .unwrap();
        write_atomic(&path, &mut df, &[]).unwrap();
        let back = read(&path).unwrap();
        assert!(back.equals_missing(&df));
        // The constant column is compressed, the distinct one stored.
        let bytes = std::fs::metadata(&path).unwrap().len();
        assert!(bytes < 5000 * 8 + 4000, "{bytes} bytes");
    }

    #[test]
    fn every_encoding_reads_back_the_same() {
        // A column for each way `encode` writes one: built pages (plain
        // doubles with and without nulls, constants of each numeric type),
        // a NaN left to polars, a one-value string dictionary, an evenly
        // stepping id, and polars' own choice.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.parquet");
        let n = 300;
        let with_nulls: Vec<Option<f64>> = (0..n)
            .map(|i| (i % 7 != 3).then_some(i as f64 * 0.5))
            .collect();
        let mut with_nan: Vec<f64> = (0..n).map(|i| i as f64).collect();
        with_nan[17] = f64::NAN;
        let mut df = DataFrame::new(
            n,
            vec![
                Column::new("run_id".into(), (0..n as u64).collect::<Vec<u64>>()),
                Column::new(
                    "every_third".into(),
                    (0..n as i64).map(|i| 3 * i - 7).collect::<Vec<_>>(),
                ),
                Column::new(
                    "steps".into(),
                    (0..n as i64).map(|i| i % 5).collect::<Vec<_>>(),
                ),
                Column::new("gear".into(), vec![2i64; n]),
                Column::new("count".into(), vec![1u32; n]),
                Column::new("failed".into(), vec![0i32; n]),
                Column::new("negative_zero".into(), vec![-0.0f64; n]),
                Column::new(
                    "plain".into(),
                    (0..n).map(|i| (i as f64).sin()).collect::<Vec<_>>(),
                ),
                Column::new("with_nulls".into(), with_nulls),
                Column::new("with_nan".into(), with_nan),
                Column::new("status".into(), vec!["ok"; n]),
                Column::new(
                    "case".into(),
                    (0..n)
                        .map(|i| if i % 2 == 0 { "a" } else { "b" })
                        .collect::<Vec<_>>(),
                ),
            ],
        )
        .unwrap();
        write_atomic(&path, &mut df, &[]).unwrap();
        let back = read(&path).unwrap();
        assert!(back.equals_missing(&df), "{back:?}");
        let zero = back
            .column("negative_zero")
            .unwrap()
            .f64()
            .unwrap()
            .get(0)
            .unwrap();
        assert!(zero == 0.0 && zero.is_sign_negative());
        // The id column is a few bytes: it is delta-encoded.
        let mut reader = ParquetReader::new(File::open(&path).unwrap());
        let meta = reader.get_metadata().unwrap();
        let id = &meta.row_groups[0].parquet_columns()[0];
        assert!(id.compressed_size() < 100, "{}", id.compressed_size());
    }
}
