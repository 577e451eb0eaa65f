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
use polars_parquet::write as pq;
use rayon::prelude::*;

use super::OutputError;
use super::atomic::{Staged, stage, stage_aside};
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
        // What the column chunks declare; `compress_zstd` chooses the level.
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
    let compress = |pages: pq::DynIter<'static, PolarsResult<pq::Page>>| {
        pages
            .map(|page| compress_zstd(page?))
            .collect::<PolarsResult<Vec<pq::CompressedPage>>>()
    };
    let columns: Vec<Vec<Vec<pq::CompressedPage>>> = arrays
        .par_iter()
        .zip(parquet_schema.fields())
        .zip(&encodings)
        .map(|((array, field), encoding)| {
            pq::array_to_columns(array, field.clone(), options, encoding)?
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

/// zstd's level for every page: a negative one, which still looks for
/// repeats but leaves literals as they are. A page of figures is a
/// thousand distinct doubles, which entropy coding shrinks by some 5 % at
/// 190 MB/s; at level −1 zstd stores their bytes at 1.7 GB/s (`zstd -b3`
/// against `zstd -b --fast=1` on a page of `final_speed_mps`). A constant
/// column, such as a parameter the sweep does not vary, still shrinks to a
/// few bytes.
const ZSTD_LEVEL: i32 = -1;

/// A page compressed with zstd at [`ZSTD_LEVEL`], with a checksum of its
/// content in the frame, and with one zstd context per thread.
/// - The checksum is what makes a torn page an error when it is read: zstd
///   verifies it, while bytes stored as they are would decode to wrong
///   values without complaint.
/// - `pq::compress` creates and frees a context per page, and with it
///   allocates and clears its tables afresh, a third of the cost of a
///   small table's page.
fn compress_zstd(page: pq::Page) -> PolarsResult<pq::CompressedPage> {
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
            let values = compress(&data[levels..]).map_err(io)?;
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
