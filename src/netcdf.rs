//! A writer for the netCDF classic format (CDF-1), enough for the WMO UAS
//! export: fixed-size dimensions, text and double attributes, and double
//! or int variables. Written from the format's specification (Unidata,
//! "The NetCDF Classic Format Specification"): a big-endian header of
//! dimensions, global attributes and variables, each name and value padded
//! to four bytes, then every variable's data at the offset the header gives.
//! The reader that judges it is libnetcdf (Python's netCDF4) in the tests.

/// An attribute value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// NC_CHAR text.
    Text(String),
    /// NC_DOUBLE values.
    Doubles(Vec<f64>),
    /// NC_INT values.
    Ints(Vec<i32>),
}

/// A variable over some of the file's dimensions.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// Name.
    pub name: String,
    /// Indices into the file's dimensions.
    pub dims: Vec<usize>,
    /// Its attributes, in order.
    pub attributes: Vec<(String, Value)>,
    /// Its values, row-major (only Doubles or Ints).
    pub data: Value,
}

/// A whole file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct File {
    /// (name, length) of each dimension; none is the record dimension.
    pub dimensions: Vec<(String, usize)>,
    /// Global attributes, in order.
    pub attributes: Vec<(String, Value)>,
    /// Variables, in order.
    pub variables: Vec<Variable>,
}

/// Why a file could not be encoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NetcdfError {
    /// A variable's values do not fill its dimensions.
    #[error("variable {name}: {got} values for a shape of {want}")]
    Shape {
        /// The variable.
        name: String,
        /// Values given.
        got: usize,
        /// Product of its dimension lengths.
        want: usize,
    },
    /// A variable names a dimension the file does not have (or one of
    /// length 0), or holds text.
    #[error("variable {0}: unknown or empty dimension, or text data")]
    Invalid(String),
    /// Past what the classic format's 32-bit offsets reach.
    #[error("file larger than the classic format's 2 GiB")]
    TooLarge,
}

const NC_DIMENSION: u32 = 0x0A;
const NC_VARIABLE: u32 = 0x0B;
const NC_ATTRIBUTE: u32 = 0x0C;
const NC_CHAR: u32 = 2;
const NC_INT: u32 = 4;
const NC_DOUBLE: u32 = 6;

fn put_u32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_be_bytes());
}

fn pad4(out: &mut Vec<u8>) {
    while out.len() % 4 != 0 {
        out.push(0);
    }
}

fn put_name(out: &mut Vec<u8>, name: &str) {
    put_u32(out, name.len() as u32);
    out.extend_from_slice(name.as_bytes());
    pad4(out);
}

fn type_and_len(v: &Value) -> (u32, usize) {
    match v {
        Value::Text(t) => (NC_CHAR, t.len()),
        Value::Doubles(d) => (NC_DOUBLE, d.len()),
        Value::Ints(i) => (NC_INT, i.len()),
    }
}

fn put_values(out: &mut Vec<u8>, v: &Value) {
    match v {
        Value::Text(t) => out.extend_from_slice(t.as_bytes()),
        Value::Doubles(d) => d.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
        Value::Ints(i) => i.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
    }
    pad4(out);
}

fn put_attributes(out: &mut Vec<u8>, attrs: &[(String, Value)]) {
    if attrs.is_empty() {
        // ABSENT: ZERO ZERO.
        put_u32(out, 0);
        put_u32(out, 0);
        return;
    }
    put_u32(out, NC_ATTRIBUTE);
    put_u32(out, attrs.len() as u32);
    for (name, v) in attrs {
        put_name(out, name);
        let (t, n) = type_and_len(v);
        put_u32(out, t);
        put_u32(out, n as u32);
        put_values(out, v);
    }
}

impl File {
    /// The file's bytes.
    pub fn encode(&self) -> Result<Vec<u8>, NetcdfError> {
        // Check shapes, and size each variable's data.
        let mut sizes = Vec::new();
        for v in &self.variables {
            let mut want = 1usize;
            for &d in &v.dims {
                let (_, len) = self
                    .dimensions
                    .get(d)
                    .ok_or_else(|| NetcdfError::Invalid(v.name.clone()))?;
                // Length 0 is the record (unlimited) dimension in this
                // format, which this writer does not write.
                if *len == 0 {
                    return Err(NetcdfError::Invalid(v.name.clone()));
                }
                want = want.checked_mul(*len).ok_or(NetcdfError::TooLarge)?;
            }
            let (t, got) = type_and_len(&v.data);
            if t == NC_CHAR {
                return Err(NetcdfError::Invalid(v.name.clone()));
            }
            if got != want {
                return Err(NetcdfError::Shape {
                    name: v.name.clone(),
                    got,
                    want,
                });
            }
            let bytes = got
                .checked_mul(if t == NC_DOUBLE { 8 } else { 4 })
                .filter(|b| *b <= i32::MAX as usize)
                .ok_or(NetcdfError::TooLarge)?;
            sizes.push(bytes.div_ceil(4) * 4);
        }
        // The header, with each variable's offset filled in once its length is known.
        let mut head = Vec::new();
        head.extend_from_slice(b"CDF\x01");
        put_u32(&mut head, 0); // numrecs: no record dimension
        if self.dimensions.is_empty() {
            put_u32(&mut head, 0);
            put_u32(&mut head, 0);
        } else {
            put_u32(&mut head, NC_DIMENSION);
            put_u32(&mut head, self.dimensions.len() as u32);
            for (name, len) in &self.dimensions {
                put_name(&mut head, name);
                put_u32(&mut head, *len as u32);
            }
        }
        put_attributes(&mut head, &self.attributes);
        let mut begin_at = Vec::new();
        if self.variables.is_empty() {
            put_u32(&mut head, 0);
            put_u32(&mut head, 0);
        } else {
            put_u32(&mut head, NC_VARIABLE);
            put_u32(&mut head, self.variables.len() as u32);
            for (v, size) in self.variables.iter().zip(&sizes) {
                put_name(&mut head, &v.name);
                put_u32(&mut head, v.dims.len() as u32);
                for &d in &v.dims {
                    put_u32(&mut head, d as u32);
                }
                put_attributes(&mut head, &v.attributes);
                put_u32(&mut head, type_and_len(&v.data).0);
                put_u32(&mut head, *size as u32);
                begin_at.push(head.len());
                put_u32(&mut head, 0); // begin, below
            }
        }
        let mut offset = head.len();
        for (at, size) in begin_at.iter().zip(&sizes) {
            let begin = u32::try_from(offset).map_err(|_| NetcdfError::TooLarge)?;
            head[*at..*at + 4].copy_from_slice(&begin.to_be_bytes());
            offset += size;
        }
        i32::try_from(offset).map_err(|_| NetcdfError::TooLarge)?;
        let mut out = head;
        for v in &self.variables {
            put_values(&mut out, &v.data);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The header of a one-dimension, one-variable file, byte for byte as
    /// the specification lays it out.
    #[test]
    fn header_layout() {
        let f = File {
            dimensions: vec![("time".into(), 2)],
            attributes: vec![("title".into(), Value::Text("ab".into()))],
            variables: vec![Variable {
                name: "x".into(),
                dims: vec![0],
                attributes: vec![],
                data: Value::Doubles(vec![1.0, -2.5]),
            }],
        };
        let b = f.encode().unwrap();
        assert_eq!(&b[..4], b"CDF\x01");
        let word = |i: usize| u32::from_be_bytes(b[i..i + 4].try_into().unwrap());
        assert_eq!(word(4), 0, "numrecs");
        assert_eq!((word(8), word(12)), (NC_DIMENSION, 1));
        assert_eq!(word(16), 4);
        assert_eq!(&b[20..24], b"time");
        assert_eq!(word(24), 2);
        assert_eq!((word(28), word(32)), (NC_ATTRIBUTE, 1));
        assert_eq!(word(36), 5);
        assert_eq!(&b[40..48], b"title\0\0\0");
        assert_eq!((word(48), word(52)), (NC_CHAR, 2));
        assert_eq!(&b[56..60], b"ab\0\0");
        assert_eq!((word(60), word(64)), (NC_VARIABLE, 1));
        assert_eq!(word(68), 1);
        assert_eq!(&b[72..76], b"x\0\0\0");
        assert_eq!((word(76), word(80)), (1, 0), "one dimension, time");
        assert_eq!((word(84), word(88)), (0, 0), "no attributes");
        assert_eq!((word(92), word(96)), (NC_DOUBLE, 16));
        let begin = word(100) as usize;
        assert_eq!(begin, 104);
        assert_eq!(b.len(), begin + 16);
        assert_eq!(
            f64::from_be_bytes(b[begin + 8..begin + 16].try_into().unwrap()),
            -2.5
        );
    }

    #[test]
    fn shapes_are_checked() {
        let f = File {
            dimensions: vec![("time".into(), 3)],
            attributes: vec![],
            variables: vec![Variable {
                name: "x".into(),
                dims: vec![0],
                attributes: vec![],
                data: Value::Doubles(vec![1.0]),
            }],
        };
        assert!(matches!(
            f.encode(),
            Err(NetcdfError::Shape { got: 1, want: 3, .. })
        ));
    }
}
