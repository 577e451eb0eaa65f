//! Parquet pages built here rather than by polars-parquet's encoders, for
//! the two kinds of column that make up most of every table: parameters
//! that a sweep does not vary (the same value in every row) and figures
//! (a double per run). polars-parquet's file writer still lays them out,
//! with the footer and schema, as for any other page; what is skipped is
//! the generic work around them.
//!
//! - A constant column is a dictionary of its one value and a data page
//!   that is one run of index 0: a few bytes, where polars' dictionary
//!   encoder clears a 32 KiB buffer of keys for every column, and a page
//!   of plain values goes through zstd to find out that it repeats.
//! - A column of doubles with no NaN is a plain page with its statistics
//!   taken in one pass; polars' kernel for them looks for NaN in scalar
//!   code (its statistics propagate NaN, so a column with one is left to
//!   it).
//!
//! The pages are those polars-parquet writes for the same column: the same
//! header, definition levels, statistics (minimum of zero as −0.0, maximum
//! as +0.0) and encodings, so readers see no difference but the bytes.
//!
//! [`column_pages`] chooses, for every column, between these and
//! polars-parquet's encoders, which it steers for two more kinds: a string
//! column of one value, and integers that step evenly (a run id).

use polars::prelude::PolarsResult;
use polars_arrow::array::{Array, DictionaryArray, PrimitiveArray, Utf8ViewArray};
use polars_arrow::datatypes::ArrowDataType;
use polars_parquet::parquet::CowBuffer;
use polars_parquet::parquet::encoding::{Encoding, hybrid_rle};
use polars_parquet::parquet::metadata::Descriptor;
use polars_parquet::parquet::page::{DataPage, DataPageHeader, DataPageHeaderV1, DictPage};
use polars_parquet::parquet::schema::Repetition;
use polars_parquet::parquet::schema::types::{ParquetType, PrimitiveType};
use polars_parquet::parquet::statistics::PrimitiveStatistics;
use polars_parquet::parquet::types::NativeType as ParquetNative;
use polars_parquet::write as pq;

/// The most rows of a page built here: polars-parquet cuts a column of
/// doubles into pages of 1 MiB at 9 bytes a row (value and validity, by
/// its estimate), and a longer column is left to it.
const MAX_PAGE_ROWS: usize = (1 << 20) / 9;

/// The pages of each leaf of `array` (one, for the flat columns of every
/// table here) for the Parquet `field`, in the first encoding that fits:
/// pages built here ([`own_pages`]); a one-value dictionary of strings
/// ([`constant_dictionary`]); `DELTA_BINARY_PACKED` for integers that step
/// evenly ([`is_integer_progression`]); else polars-parquet's encoders
/// with `encoding`, one per leaf.
pub fn column_pages(
    array: &dyn Array,
    field: &ParquetType,
    options: pq::WriteOptions,
    encoding: &[Encoding],
) -> PolarsResult<Vec<Vec<pq::Page>>> {
    if let Some(pages) = own_pages(array, field) {
        return Ok(vec![pages]);
    }
    let leaves = match constant_dictionary(array) {
        Some(dictionary) => pq::array_to_columns(
            dictionary,
            field.clone(),
            options,
            &[Encoding::RleDictionary],
        )?,
        None if is_integer_progression(array) => pq::array_to_columns(
            array,
            field.clone(),
            options,
            &[Encoding::DeltaBinaryPacked],
        )?,
        None => pq::array_to_columns(array, field.clone(), options, encoding)?,
    };
    leaves
        .into_iter()
        .map(|pages| pages.collect::<PolarsResult<Vec<pq::Page>>>())
        .collect()
}

/// The pages of `array` for the leaf `field`, when they are of a kind
/// built here (see the module's documentation); `None` leaves the column
/// to polars-parquet.
fn own_pages(array: &dyn Array, field: &ParquetType) -> Option<Vec<pq::Page>> {
    let ParquetType::PrimitiveType(leaf) = field else {
        return None;
    };
    if array.len() > MAX_PAGE_ROWS {
        return None;
    }
    let any = array.as_any();
    macro_rules! constant {
        ($t:ty, $p:ty) => {{
            let values = any.downcast_ref::<PrimitiveArray<$t>>()?.values();
            // Same bits, so that −0.0 and 0.0 (or two NaNs) stay apart.
            let first = values.first()?.to_le_bytes();
            if array.null_count() == 0 && values.iter().all(|v| v.to_le_bytes() == first) {
                // Integers keep the cast polars-parquet makes (u64 as i64).
                return Some(constant_pages::<$p>(values[0] as $p, array.len(), leaf));
            }
        }};
    }
    match array.dtype() {
        ArrowDataType::Float64 => {
            constant!(f64, f64);
            return plain_doubles(any.downcast_ref::<PrimitiveArray<f64>>()?, leaf);
        }
        ArrowDataType::Float32 => constant!(f32, f32),
        ArrowDataType::Int64 => constant!(i64, i64),
        ArrowDataType::UInt64 => constant!(u64, i64),
        ArrowDataType::Int32 => constant!(i32, i32),
        ArrowDataType::UInt32 => constant!(u32, i32),
        _ => {}
    }
    None
}

/// A column of strings that holds one value in every row, with no nulls
/// (a status that every run shares), as a dictionary of that value:
/// polars otherwise estimates the column's distinct values (HyperLogLog)
/// and hashes them to learn as much. Numeric columns of one value are
/// built by [`own_pages`].
fn constant_dictionary(array: &dyn Array) -> Option<Box<dyn Array>> {
    if array.len() < 2 || array.null_count() > 0 {
        return None;
    }
    let strings = array.as_any().downcast_ref::<Utf8ViewArray>()?;
    let first = strings.value(0);
    if !strings.values_iter().all(|v| v == first) {
        return None;
    }
    let keys = PrimitiveArray::<u32>::from_vec(vec![0; array.len()]);
    let dictionary = DictionaryArray::try_from_keys(keys, array.sliced(0, 1), false).ok()?;
    Some(dictionary.boxed())
}

/// Whether an integer column steps by the same amount from row to row,
/// with no nulls: a run id. Delta-encoded (`DELTA_BINARY_PACKED`), such a
/// column is a few bytes whatever its length, where a dictionary of
/// distinct values would be its length in values and keys, through zstd.
fn is_integer_progression(array: &dyn Array) -> bool {
    /// Whether the values step evenly, in i64: the type that the encoder
    /// takes them in, so larger values are left to the other encodings.
    fn progression<T: Copy + Into<i128>>(values: &[T]) -> bool {
        let in_i64 = |v: i128| i128::from(i64::MIN) <= v && v <= i128::from(i64::MAX);
        let [a, b, ..] = values else {
            return false;
        };
        let step = (*b).into() - (*a).into();
        in_i64(step)
            && values.iter().all(|&v| in_i64(v.into()))
            && values.windows(2).all(|w| w[1].into() - w[0].into() == step)
    }
    if array.null_count() > 0 {
        return false;
    }
    let any = array.as_any();
    match array.dtype() {
        ArrowDataType::Int64 => any
            .downcast_ref::<PrimitiveArray<i64>>()
            .is_some_and(|a| progression(a.values())),
        ArrowDataType::UInt64 => any
            .downcast_ref::<PrimitiveArray<u64>>()
            .is_some_and(|a| progression(a.values())),
        _ => false,
    }
}

/// A dictionary page of `value` and a data page of `rows` indices to it,
/// none null.
fn constant_pages<P: ParquetNative>(value: P, rows: usize, leaf: &PrimitiveType) -> Vec<pq::Page> {
    let dictionary = DictPage::new(
        CowBuffer::Owned(value.to_le_bytes().as_ref().to_vec()),
        1,
        false,
    );
    let mut buffer = Vec::with_capacity(16);
    // No nulls: a definition level of 1 for every row, as one run.
    pq::write_def_levels(&mut buffer, is_optional(leaf), None, rows, pq::Version::V1)
        .expect("writing to a Vec");
    // The indices: a bit width of 0, then one run of `rows` zeros.
    buffer.push(0);
    <u32 as hybrid_rle::Encoder<u32>>::run_length_encode(&mut buffer, rows, 0, 0)
        .expect("writing to a Vec");
    let statistics = PrimitiveStatistics::<P> {
        primitive_type: leaf.clone(),
        null_count: Some(0),
        distinct_count: None,
        min_value: Some(value.norm_min()),
        max_value: Some(value.norm_max()),
    };
    let data = data_page(
        buffer,
        rows,
        Encoding::RleDictionary,
        statistics.serialize(),
        leaf,
    );
    vec![pq::Page::Dict(dictionary), pq::Page::Data(data)]
}

/// A plain page of `array`'s doubles when none is NaN.
fn plain_doubles(array: &PrimitiveArray<f64>, leaf: &PrimitiveType) -> Option<Vec<pq::Page>> {
    let rows = array.len();
    let nulls = array.null_count();
    let validity = array.validity().filter(|_| nulls > 0);
    let mut buffer = Vec::with_capacity(rows * 8 + 16);
    pq::write_def_levels(
        &mut buffer,
        is_optional(leaf),
        validity,
        rows,
        pq::Version::V1,
    )
    .expect("writing to a Vec");
    let (min, max, any_nan) = match validity {
        None => {
            let values = array.values().as_slice();
            let start = buffer.len();
            buffer.resize(start + 8 * values.len(), 0);
            for (out, v) in buffer[start..].chunks_exact_mut(8).zip(values) {
                out.copy_from_slice(&v.to_le_bytes());
            }
            min_max_nan(values)
        }
        Some(_) => {
            let values: Vec<f64> = array.non_null_values_iter().collect();
            for v in &values {
                buffer.extend_from_slice(&v.to_le_bytes());
            }
            min_max_nan(&values)
        }
    };
    if any_nan {
        return None;
    }
    let (min_value, max_value) = if nulls == rows {
        (None, None)
    } else {
        (Some(min.norm_min()), Some(max.norm_max()))
    };
    let statistics = PrimitiveStatistics::<f64> {
        primitive_type: leaf.clone(),
        null_count: Some(nulls as i64),
        distinct_count: None,
        min_value,
        max_value,
    };
    let data = data_page(buffer, rows, Encoding::Plain, statistics.serialize(), leaf);
    Some(vec![pq::Page::Data(data)])
}

/// The least and greatest of `values` (infinities when empty), and
/// whether one is NaN. Eight running minima and maxima, which do not wait
/// on each other as one fold would, by comparison (NaN compares false, so
/// it never becomes one; `f64::min` would order it).
fn min_max_nan(values: &[f64]) -> (f64, f64, bool) {
    const LANES: usize = 8;
    let (mut lo, mut hi) = ([f64::INFINITY; LANES], [f64::NEG_INFINITY; LANES]);
    let mut nan = [false; LANES];
    let mut take = |lane: usize, v: f64| {
        lo[lane] = if v < lo[lane] { v } else { lo[lane] };
        hi[lane] = if v > hi[lane] { v } else { hi[lane] };
        nan[lane] |= v.is_nan();
    };
    let chunks = values.chunks_exact(LANES);
    let rest = chunks.remainder();
    for chunk in chunks {
        for (lane, &v) in chunk.iter().enumerate() {
            take(lane, v);
        }
    }
    for (lane, &v) in rest.iter().enumerate() {
        take(lane, v);
    }
    let min = lo
        .into_iter()
        .fold(f64::INFINITY, |a, b| if b < a { b } else { a });
    let max = hi
        .into_iter()
        .fold(f64::NEG_INFINITY, |a, b| if b > a { b } else { a });
    (min, max, nan.contains(&true))
}

fn is_optional(leaf: &PrimitiveType) -> bool {
    leaf.field_info.repetition == Repetition::Optional
}

/// A version 1 data page of `rows` rows, as polars-parquet builds one.
fn data_page(
    buffer: Vec<u8>,
    rows: usize,
    encoding: Encoding,
    statistics: polars_parquet::parquet::statistics::ParquetStatistics,
    leaf: &PrimitiveType,
) -> DataPage {
    let header = DataPageHeader::V1(DataPageHeaderV1 {
        num_values: rows as i32,
        encoding: encoding.into(),
        definition_level_encoding: Encoding::Rle.into(),
        repetition_level_encoding: Encoding::Rle.into(),
        statistics: Some(statistics),
    });
    let descriptor = Descriptor {
        primitive_type: leaf.clone(),
        max_def_level: 0,
        max_rep_level: 0,
    };
    DataPage::new(header, CowBuffer::Owned(buffer), descriptor, rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use polars_arrow::bitmap::Bitmap;

    /// The pages polars-parquet builds for the same column, with the
    /// options output::parquet uses.
    fn polars_pages(array: &dyn Array, field: &ParquetType, encoding: Encoding) -> Vec<pq::Page> {
        let options = pq::WriteOptions {
            statistics: pq::StatisticsOptions::default(),
            version: pq::Version::V1,
            compression: pq::CompressionOptions::Zstd(None),
            data_page_size: None,
        };
        pq::array_to_columns(array, field.clone(), options, &[encoding])
            .expect("encodes")
            .into_iter()
            .flatten()
            .map(|p| p.expect("page"))
            .collect()
    }

    fn leaf_of(dtype: ArrowDataType) -> ParquetType {
        let field = polars_arrow::datatypes::Field::new("x".into(), dtype, true);
        pq::to_parquet_type(&field).expect("a parquet type")
    }

    fn same_pages(a: &[pq::Page], b: &[pq::Page]) {
        assert_eq!(a.len(), b.len());
        for (a, b) in a.iter().zip(b) {
            match (a, b) {
                (pq::Page::Data(a), pq::Page::Data(b)) => {
                    // Neither header nor descriptor compares; their
                    // debug forms show every field.
                    assert_eq!(format!("{:?}", a.header()), format!("{:?}", b.header()));
                    assert_eq!(a.buffer(), b.buffer());
                    assert_eq!(a.num_rows, b.num_rows);
                    assert_eq!(format!("{:?}", a.descriptor), format!("{:?}", b.descriptor));
                }
                (pq::Page::Dict(a), pq::Page::Dict(b)) => {
                    assert_eq!(&a.buffer[..], &b.buffer[..]);
                    assert_eq!(a.num_values, b.num_values);
                }
                _ => panic!("different kinds of page"),
            }
        }
    }

    #[test]
    fn plain_doubles_are_polars_pages() {
        let field = leaf_of(ArrowDataType::Float64);
        let values = vec![2.5, -0.0, 1e300, -3.0, 0.0, 7.25];
        for validity in [
            None,
            Some(Bitmap::from([true, false, true, true, false, true])),
        ] {
            let array = PrimitiveArray::<f64>::from_vec(values.clone()).with_validity(validity);
            let ours = own_pages(&array, &field).expect("built here");
            same_pages(&ours, &polars_pages(&array, &field, Encoding::Plain));
        }
        // Minimum and maximum of zeros, and a column of nulls only.
        let zeros = PrimitiveArray::<f64>::from_vec(vec![0.0, -0.0, 0.0]);
        same_pages(
            &own_pages(&zeros, &field).expect("built here"),
            &polars_pages(&zeros, &field, Encoding::Plain),
        );
        let nulls = PrimitiveArray::<f64>::from_vec(vec![1.0, 2.0])
            .with_validity(Some(Bitmap::from([false, false])));
        same_pages(
            &own_pages(&nulls, &field).expect("built here"),
            &polars_pages(&nulls, &field, Encoding::Plain),
        );
    }

    #[test]
    fn min_max_nan_over_lanes_and_rest() {
        let values: Vec<f64> = (0..19).map(|i| ((i * 7) % 19) as f64 - 9.0).collect();
        assert_eq!(min_max_nan(&values), (-9.0, 9.0, false));
        assert_eq!(min_max_nan(&values[..3]), (-9.0, 5.0, false));
        assert_eq!(min_max_nan(&[]), (f64::INFINITY, f64::NEG_INFINITY, false));
        let mut with_nan = values.clone();
        with_nan[17] = f64::NAN;
        assert!(min_max_nan(&with_nan).2);
    }

    #[test]
    fn a_column_with_nan_is_left_to_polars() {
        let field = leaf_of(ArrowDataType::Float64);
        let array = PrimitiveArray::<f64>::from_vec(vec![1.0, f64::NAN, 2.0]);
        assert!(own_pages(&array, &field).is_none());
    }

    #[test]
    fn constant_columns_are_polars_dictionary_pages() {
        // polars' own one-value dictionary of the same column.
        fn check<T: polars_arrow::types::NativeType>(dtype: ArrowDataType, value: T) {
            let field = leaf_of(dtype.clone());
            let array = PrimitiveArray::<T>::from_vec(vec![value; 1000]).to(dtype.clone());
            let keys = PrimitiveArray::<u32>::from_vec(vec![0; 1000]);
            let dictionary = polars_arrow::array::DictionaryArray::try_from_keys(
                keys,
                array.clone().sliced(0, 1).boxed(),
                false,
            )
            .expect("a dictionary");
            same_pages(
                &own_pages(&array, &field).expect("built here"),
                &polars_pages(&dictionary, &field, Encoding::RleDictionary),
            );
        }
        check(ArrowDataType::Float64, 2.5f64);
        check(ArrowDataType::Float64, -0.0f64);
        check(ArrowDataType::Float32, 0.75f32);
        check(ArrowDataType::Int64, -7i64);
        check(ArrowDataType::UInt64, u64::MAX);
        check(ArrowDataType::Int32, 3i32);
        check(ArrowDataType::UInt32, 1u32);
        // Two zeros of different sign are not one value, nor is a column
        // with a null.
        let field = leaf_of(ArrowDataType::Int64);
        let with_null = PrimitiveArray::<i64>::from_vec(vec![4, 4, 4])
            .with_validity(Some(Bitmap::from([true, false, true])));
        assert!(own_pages(&with_null, &field).is_none());
        let field = leaf_of(ArrowDataType::Float64);
        let zeros = PrimitiveArray::<f64>::from_vec(vec![0.0, -0.0]);
        let pages = own_pages(&zeros, &field).expect("plain doubles");
        assert!(matches!(pages[..], [pq::Page::Data(_)]));
    }
}
