//! Parses, checks and compiles the user's expression `y = f(x, z)`.
//!
//! The text is tokenized and put in reverse Polish order by meval 0.2 (so the grammar,
//! precedence and number syntax are exactly meval's), then every name and argument count is
//! checked against the variables `x`, `z`, the constants `pi`, `e` and meval's built-in
//! functions, so that mistakes are reported once, with a column, before any sampling. The
//! checked RPN is compiled into a flat program for a small stack machine: constant
//! subexpressions are folded, and [`Expression::eval_row`] runs each instruction over a whole
//! block of samples. Every operation is the one meval performs, in the same order, so the
//! results are bit-identical to meval's own evaluation, with one exception: where `max` or
//! `min` compares 0 with −0, meval may return either zero, and this module decides the tie
//! (+0 for `max`, −0 for `min`; see `max_step`), so a value that depends on the sign of
//! that zero may differ from meval's (the zero itself, or `1/max(x, z)` at (−0, 0): +inf
//! here). [`Expression::eval`] and [`Expression::eval_row`] agree bit for bit always.

use std::cell::RefCell;

use meval::shunting_yard::{to_rpn, RPNError};
use meval::tokenizer::{tokenize, Operation, ParseError, Token};

use crate::error::{Error, Result};

/// Longest expression accepted, in characters (documented limit).
pub const MAX_EXPRESSION_CHARS: usize = 10_000;
/// Deepest evaluation stack accepted (documented limit).
pub const MAX_STACK_DEPTH: usize = 1_000;

/// A checked and compiled expression `f(x, z)`.
#[derive(Clone, Debug)]
pub struct Expression {
    source: String,
    program: Vec<Op>,
    /// Largest stack the (folded) program needs; at least 1.
    depth: usize,
}

impl Expression {
    /// Parses, checks and compiles. `input` as typed by the user.
    ///
    /// A leading `y =` is accepted and dropped. Errors are [`Error::Expression`] with a
    /// column into `input`.
    pub fn parse(input: &str) -> Result<Expression> {
        let (offset, src) = strip_input(input)?;
        let fail = |message: String, byte: usize| expression_error(input, message, offset + byte);

        if let Some((byte, _)) = src.char_indices().nth(MAX_EXPRESSION_CHARS) {
            return Err(fail(
                format!("the expression is longer than {MAX_EXPRESSION_CHARS} characters"),
                byte,
            ));
        }

        let tokens = tokenize(src).map_err(|e| {
            let (message, byte) = describe_parse_error(src, &e);
            fail(message, byte)
        })?;
        let starts = token_starts(src, &tokens);
        let start_of = |i: usize| starts.get(i).copied().unwrap_or(src.len());

        // to_rpn reorders tokens and forgets where they came from; naming every variable and
        // function by its token index lets names, arities and columns be recovered afterwards.
        let tagged: Vec<Token> = tokens
            .iter()
            .enumerate()
            .map(|(i, t)| match t {
                Token::Var(_) => Token::Var(i.to_string()),
                Token::Func(_, n) => Token::Func(i.to_string(), *n),
                other => other.clone(),
            })
            .collect();
        let rpn = to_rpn(&tagged).map_err(|e| {
            let (message, token) = describe_rpn_error(&e);
            fail(message, token.map_or(0, start_of))
        })?;

        let mut arity = vec![0usize; tokens.len()];
        for t in &rpn {
            if let Token::Func(tag, Some(n)) = t {
                if let Some(slot) = tag.parse::<usize>().ok().and_then(|i| arity.get_mut(i)) {
                    *slot = *n;
                }
            }
        }
        // In input order, so that the first mistake the user made is the one reported.
        for (i, t) in tokens.iter().enumerate() {
            let problem = match t {
                Token::Var(name) => check_variable(name),
                Token::Func(name, _) => check_function(name, arity[i]),
                _ => None,
            };
            if let Some(message) = problem {
                return Err(fail(message, start_of(i)));
            }
        }

        let operand_starts: Vec<usize> = tokens
            .iter()
            .enumerate()
            .filter(|(_, t)| matches!(t, Token::Number(_) | Token::Var(_)))
            .map(|(i, _)| start_of(i))
            .collect();
        let program = compile(&rpn, &tokens, &operand_starts).map_err(|(m, b)| fail(m, b))?;
        let depth = stack_depth(&program).ok_or_else(|| {
            let (message, byte) = internal_error();
            fail(message, byte)
        })?;

        Ok(Expression {
            source: src.to_string(),
            program,
            depth,
        })
    }

    /// The expression text used (trimmed, without a leading `y =`).
    pub fn source(&self) -> &str {
        &self.source
    }

    /// f(x, z). NaN/inf are returned as computed (the caller decides what they mean).
    pub fn eval(&self, x: f64, z: f64) -> f64 {
        // Small fixed stacks cover practically every expression without touching the heap;
        // the thread-local one is for the rare deep expression.
        if self.depth <= 8 {
            run_scalar(&self.program, &mut [0.0; 8], x, z)
        } else if self.depth <= 32 {
            run_scalar(&self.program, &mut [0.0; 32], x, z)
        } else {
            let deep = |stack: &mut Vec<f64>| {
                if stack.len() < self.depth {
                    stack.resize(self.depth, 0.0);
                }
                run_scalar(&self.program, stack, x, z)
            };
            DEEP_STACK
                .try_with(|cell| cell.try_borrow_mut().ok().map(|mut s| deep(&mut s)))
                .ok()
                .flatten()
                .unwrap_or_else(|| deep(&mut Vec::new()))
        }
    }

    /// `out[i] = f(xs[i], z)` for every i (out is resized/overwritten to xs.len()); gives
    /// bit-identical results to [`Expression::eval`].
    pub fn eval_row(&self, xs: &[f64], z: f64, out: &mut Vec<f64>) {
        out.clear();
        out.resize(xs.len(), 0.0);
        if xs.is_empty() {
            return;
        }
        // Blocks keep the per-slot buffers in L1 cache however long the row is.
        let chunk = (ROW_BUDGET / self.depth)
            .clamp(MIN_CHUNK, MAX_CHUNK)
            .min(xs.len());
        let mut scratch = vec![0.0; self.depth * chunk];
        let mut vals = Vec::with_capacity(self.depth);
        for (xc, oc) in xs.chunks(chunk).zip(out.chunks_mut(chunk)) {
            vals.clear();
            run_block(&self.program, xc, z, &mut scratch, chunk, &mut vals);
            match vals.first() {
                Some(Val::Scalar(v)) => oc.fill(*v),
                Some(Val::X) => oc.copy_from_slice(xc),
                Some(Val::Buffer) => oc.copy_from_slice(&scratch[..oc.len()]),
                None => oc.fill(f64::NAN),
            }
        }
    }
}

thread_local! {
    static DEEP_STACK: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
}

/// Number of f64 slots a row evaluation aims to use for its buffers.
const ROW_BUDGET: usize = 4096;
const MIN_CHUNK: usize = 16;
const MAX_CHUNK: usize = 256;

// ---------------------------------------------------------------------------------------
// The program

/// One instruction of the stack machine.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Op {
    Const(f64),
    X,
    Z,
    Unary(Unary),
    Binary(Binary),
    /// meval's `max` over the top n values.
    Max(usize),
    /// meval's `min` over the top n values.
    Min(usize),
}

macro_rules! unary_functions {
    ($($variant:ident $name:literal $f:path,)*) => {
        /// A one-argument operation: negation or one of meval's one-argument built-ins.
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        enum Unary {
            Neg,
            $($variant,)*
        }

        impl Unary {
            fn from_name(name: &str) -> Option<Unary> {
                match name {
                    $($name => Some(Unary::$variant),)*
                    _ => None,
                }
            }

            #[inline(always)]
            fn apply(self, v: f64) -> f64 {
                match self {
                    Unary::Neg => -v,
                    $(Unary::$variant => $f(v),)*
                }
            }

            /// Dispatches once, so that the loop inside is specialised to one function.
            fn apply_row(self, out: &mut [f64], a: Arg<'_>) {
                match self {
                    Unary::Neg => map_row(out, a, |v| Unary::Neg.apply(v)),
                    $(Unary::$variant => map_row(out, a, |v| Unary::$variant.apply(v)),)*
                }
            }
        }

        const UNARY_NAMES: &[&str] = &[$($name),*];
    };
}

// The same functions, under the same names, as meval's `Context::new`.
unary_functions! {
    Sqrt "sqrt" f64::sqrt,
    Exp "exp" f64::exp,
    Ln "ln" f64::ln,
    Abs "abs" f64::abs,
    Sin "sin" f64::sin,
    Cos "cos" f64::cos,
    Tan "tan" f64::tan,
    Asin "asin" f64::asin,
    Acos "acos" f64::acos,
    Atan "atan" f64::atan,
    Sinh "sinh" f64::sinh,
    Cosh "cosh" f64::cosh,
    Tanh "tanh" f64::tanh,
    Asinh "asinh" f64::asinh,
    Acosh "acosh" f64::acosh,
    Atanh "atanh" f64::atanh,
    Floor "floor" f64::floor,
    Ceil "ceil" f64::ceil,
    Round "round" f64::round,
    Signum "signum" f64::signum,
}

/// A two-argument operation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Binary {
    Add,
    Sub,
    Mul,
    Div,
    Rem,
    Pow,
    Atan2,
}

impl Binary {
    #[inline(always)]
    fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            Binary::Add => a + b,
            Binary::Sub => a - b,
            Binary::Mul => a * b,
            Binary::Div => a / b,
            Binary::Rem => a % b,
            Binary::Pow => a.powf(b),
            Binary::Atan2 => a.atan2(b),
        }
    }

    fn apply_row(self, out: &mut [f64], a: Arg<'_>, b: Arg<'_>) {
        match self {
            Binary::Add => zip_row(out, a, b, |p, q| Binary::Add.apply(p, q)),
            Binary::Sub => zip_row(out, a, b, |p, q| Binary::Sub.apply(p, q)),
            Binary::Mul => zip_row(out, a, b, |p, q| Binary::Mul.apply(p, q)),
            Binary::Div => zip_row(out, a, b, |p, q| Binary::Div.apply(p, q)),
            Binary::Rem => zip_row(out, a, b, |p, q| Binary::Rem.apply(p, q)),
            Binary::Pow => zip_row(out, a, b, |p, q| Binary::Pow.apply(p, q)),
            Binary::Atan2 => zip_row(out, a, b, |p, q| Binary::Atan2.apply(p, q)),
        }
    }
}

/// One step of the fold of `max(…)`: meval folds from −inf with `f64::max`, which skips a
/// NaN (so `max(NaN)` is −inf, not NaN), and so does this. But `f64::max(0.0, -0.0)` may
/// return either zero, depending on how each call site is compiled (inlined, vectorised,
/// constant-folded), so `eval`, `eval_row` and the constant folding could disagree in the
/// sign of a zero. Here a tie of 0 and −0 gives +0, wherever the step runs: the three agree
/// bit for bit always. meval's own fold leaves the tie to how it was compiled, and the
/// zero's sign carries on (`1/max(x, z)` at (−0, 0) is +inf here, and −inf in meval as
/// built here): against meval whose max and min decide the tie by this rule, every value,
/// NaN and infinities included, is meval's exactly.
#[inline(always)]
fn max_step(acc: f64, v: f64) -> f64 {
    if acc == v {
        // Equal: the same bits, or 0 and −0, of which +0 has the sign bit clear.
        f64::from_bits(acc.to_bits() & v.to_bits())
    } else {
        acc.max(v)
    }
}

/// One step of the fold of `min(…)`, from +inf: as [`max_step`], except that a tie of 0
/// and −0 gives −0.
#[inline(always)]
fn min_step(acc: f64, v: f64) -> f64 {
    if acc == v {
        // Equal: the same bits, or 0 and −0, of which −0 has the sign bit set.
        f64::from_bits(acc.to_bits() | v.to_bits())
    } else {
        acc.min(v)
    }
}

/// meval's own evaluation of `src` in x and z, its `max` and `min` folding with
/// [`max_step`] and [`min_step`] (from −inf and +inf, as meval folds with `f64::max` and
/// `f64::min`): what [`Expression::eval`] gives bit for bit, NaN and zero signs included.
/// For tests and the fuzz targets; `None` where meval rejects `src`.
#[doc(hidden)]
pub fn meval_with_zero_ties(src: &str) -> Option<impl Fn(f64, f64) -> f64> {
    let mut ctx = meval::Context::new();
    ctx.funcn(
        "max",
        |xs: &[f64]| xs.iter().fold(f64::NEG_INFINITY, |m, &x| max_step(m, x)),
        1..,
    );
    ctx.funcn(
        "min",
        |xs: &[f64]| xs.iter().fold(f64::INFINITY, |m, &x| min_step(m, x)),
        1..,
    );
    let e = src.parse::<meval::Expr>().ok()?;
    e.bind2_with_context(ctx, "x", "z").ok()
}

/// Turns the checked RPN into a program, folding subexpressions that use neither x nor z.
/// Errors are (message, byte in the source).
fn compile(
    rpn: &[Token],
    tokens: &[Token],
    operand_starts: &[usize],
) -> std::result::Result<Vec<Op>, (String, usize)> {
    let mut ops: Vec<Op> = Vec::with_capacity(rpn.len());
    // One entry per value on the stack: Some(v) if it is the constant v, in which case its
    // code is the single op Const(v) (entries' code is contiguous, in stack order), so
    // folding an operation on constants only has to replace the last few ops.
    let mut stack: Vec<Option<f64>> = Vec::new();
    let mut operands = 0usize;

    for t in rpn {
        match t {
            Token::Number(_) | Token::Var(_) => {
                if stack.len() >= MAX_STACK_DEPTH {
                    let byte = operand_starts.get(operands).copied().unwrap_or(0);
                    return Err((
                        format!(
                            "expression is nested too deeply (more than {MAX_STACK_DEPTH} levels)"
                        ),
                        byte,
                    ));
                }
                operands += 1;
                let op = match t {
                    Token::Number(v) => Op::Const(*v),
                    Token::Var(tag) => match original_name(tag, tokens) {
                        Some("x") => Op::X,
                        Some("z") => Op::Z,
                        Some("pi") => Op::Const(std::f64::consts::PI),
                        Some("e") => Op::Const(std::f64::consts::E),
                        _ => return Err(internal_error()),
                    },
                    _ => return Err(internal_error()),
                };
                stack.push(match op {
                    Op::Const(v) => Some(v),
                    _ => None,
                });
                ops.push(op);
            }
            Token::Unary(Operation::Plus) => {
                if stack.is_empty() {
                    return Err(internal_error());
                }
            }
            Token::Unary(Operation::Minus) => push_unary(&mut ops, &mut stack, Unary::Neg)?,
            Token::Binary(op) => {
                let b = match op {
                    Operation::Plus => Binary::Add,
                    Operation::Minus => Binary::Sub,
                    Operation::Times => Binary::Mul,
                    Operation::Div => Binary::Div,
                    Operation::Rem => Binary::Rem,
                    Operation::Pow => Binary::Pow,
                };
                push_binary(&mut ops, &mut stack, b)?;
            }
            Token::Func(tag, Some(n)) => {
                let name = original_name(tag, tokens).ok_or_else(internal_error)?;
                match (name, *n) {
                    ("atan2", 2) => push_binary(&mut ops, &mut stack, Binary::Atan2)?,
                    ("max", n) if n >= 1 => push_fold(&mut ops, &mut stack, n, true)?,
                    ("min", n) if n >= 1 => push_fold(&mut ops, &mut stack, n, false)?,
                    (name, 1) => {
                        let u = Unary::from_name(name).ok_or_else(internal_error)?;
                        push_unary(&mut ops, &mut stack, u)?;
                    }
                    _ => return Err(internal_error()),
                }
            }
            _ => return Err(internal_error()),
        }
    }
    if stack.len() != 1 {
        return Err(internal_error());
    }
    Ok(ops)
}

type CompileResult = std::result::Result<(), (String, usize)>;

fn internal_error() -> (String, usize) {
    (
        "the expression could not be compiled (internal error)".to_string(),
        0,
    )
}

fn push_unary(ops: &mut Vec<Op>, stack: &mut [Option<f64>], u: Unary) -> CompileResult {
    match stack.last_mut() {
        Some(Some(v)) => {
            *v = u.apply(*v);
            ops.pop();
            ops.push(Op::Const(*v));
        }
        Some(None) => ops.push(Op::Unary(u)),
        None => return Err(internal_error()),
    }
    Ok(())
}

fn push_binary(ops: &mut Vec<Op>, stack: &mut Vec<Option<f64>>, b: Binary) -> CompileResult {
    let (Some(right), Some(left)) = (stack.pop(), stack.pop()) else {
        return Err(internal_error());
    };
    match (left, right) {
        (Some(l), Some(r)) => {
            let v = b.apply(l, r);
            ops.truncate(ops.len().saturating_sub(2));
            ops.push(Op::Const(v));
            stack.push(Some(v));
        }
        _ => {
            ops.push(Op::Binary(b));
            stack.push(None);
        }
    }
    Ok(())
}

fn push_fold(
    ops: &mut Vec<Op>,
    stack: &mut Vec<Option<f64>>,
    n: usize,
    max: bool,
) -> CompileResult {
    let Some(base) = stack.len().checked_sub(n) else {
        return Err(internal_error());
    };
    let args = &stack[base..];
    if args.iter().all(Option::is_some) {
        let (init, step): (f64, fn(f64, f64) -> f64) = if max {
            (f64::NEG_INFINITY, max_step)
        } else {
            (f64::INFINITY, min_step)
        };
        let v = args.iter().flatten().fold(init, |m, &a| step(m, a));
        stack.truncate(base);
        ops.truncate(ops.len().saturating_sub(n));
        ops.push(Op::Const(v));
        stack.push(Some(v));
    } else {
        stack.truncate(base);
        ops.push(if max { Op::Max(n) } else { Op::Min(n) });
        stack.push(None);
    }
    Ok(())
}

/// The name a tagged RPN token stood for.
fn original_name<'a>(tag: &str, tokens: &'a [Token]) -> Option<&'a str> {
    match tokens.get(tag.parse::<usize>().ok()?)? {
        Token::Var(name) | Token::Func(name, _) => Some(name),
        _ => None,
    }
}

/// The largest stack `program` needs, or None if it is not well formed (which would make
/// the evaluators index out of bounds, so it is checked once here).
fn stack_depth(program: &[Op]) -> Option<usize> {
    let mut len = 0usize;
    let mut depth = 0usize;
    for op in program {
        len = match *op {
            Op::Const(_) | Op::X | Op::Z => len + 1,
            Op::Unary(_) => len.checked_sub(1)? + 1,
            Op::Binary(_) => len.checked_sub(2)? + 1,
            Op::Max(n) | Op::Min(n) => len.checked_sub(n.max(1))? + 1,
        };
        depth = depth.max(len);
    }
    (len == 1).then_some(depth)
}

// ---------------------------------------------------------------------------------------
// Evaluation

/// `stack` must hold at least the program's depth. The top of the stack is kept in a local,
/// out of memory, since most operations only touch it.
fn run_scalar(program: &[Op], stack: &mut [f64], x: f64, z: f64) -> f64 {
    // The values are stack[1..sp] and then `top`; stack[0] receives the meaningless initial
    // `top` on the first push, which keeps push branch-free.
    let mut top = f64::NAN;
    let mut sp = 0usize;
    for op in program {
        match *op {
            Op::Const(c) => {
                stack[sp] = top;
                sp += 1;
                top = c;
            }
            Op::X => {
                stack[sp] = top;
                sp += 1;
                top = x;
            }
            Op::Z => {
                stack[sp] = top;
                sp += 1;
                top = z;
            }
            Op::Unary(u) => top = u.apply(top),
            Op::Binary(b) => {
                sp -= 1;
                top = b.apply(stack[sp], top);
            }
            Op::Max(n) => {
                let base = sp + 1 - n;
                let m = stack[base..sp]
                    .iter()
                    .fold(f64::NEG_INFINITY, |m, &v| max_step(m, v));
                top = max_step(m, top);
                sp = base;
            }
            Op::Min(n) => {
                let base = sp + 1 - n;
                let m = stack[base..sp]
                    .iter()
                    .fold(f64::INFINITY, |m, &v| min_step(m, v));
                top = min_step(m, top);
                sp = base;
            }
        }
    }
    top
}

/// Where a value on the row stack lives. A buffer value at stack position p is always in
/// buffer p of the scratch space, so no bookkeeping beyond this tag is needed.
#[derive(Clone, Copy, Debug)]
enum Val {
    /// The same for every sample of the block (constants, z, and anything made of them).
    Scalar(f64),
    /// The block's x values themselves, not copied.
    X,
    /// Buffer p of the scratch space.
    Buffer,
}

/// An operand of a row operation.
#[derive(Clone, Copy)]
enum Arg<'a> {
    /// The output buffer itself (the operation runs in place).
    Out,
    Const(f64),
    Slice(&'a [f64]),
}

#[inline(always)]
fn map_row(out: &mut [f64], a: Arg<'_>, f: impl Fn(f64) -> f64) {
    match a {
        Arg::Out => out.iter_mut().for_each(|o| *o = f(*o)),
        Arg::Const(a) => out.fill(f(a)),
        Arg::Slice(a) => out.iter_mut().zip(a).for_each(|(o, &a)| *o = f(a)),
    }
}

#[inline(always)]
fn zip_row(out: &mut [f64], a: Arg<'_>, b: Arg<'_>, f: impl Fn(f64, f64) -> f64) {
    match (a, b) {
        (Arg::Out, Arg::Out) => out.iter_mut().for_each(|o| *o = f(*o, *o)),
        (Arg::Out, Arg::Const(b)) => out.iter_mut().for_each(|o| *o = f(*o, b)),
        (Arg::Out, Arg::Slice(b)) => out.iter_mut().zip(b).for_each(|(o, &b)| *o = f(*o, b)),
        (Arg::Const(a), Arg::Out) => out.iter_mut().for_each(|o| *o = f(a, *o)),
        (Arg::Const(a), Arg::Const(b)) => out.fill(f(a, b)),
        (Arg::Const(a), Arg::Slice(b)) => out.iter_mut().zip(b).for_each(|(o, &b)| *o = f(a, b)),
        (Arg::Slice(a), Arg::Out) => out.iter_mut().zip(a).for_each(|(o, &a)| *o = f(a, *o)),
        (Arg::Slice(a), Arg::Const(b)) => out.iter_mut().zip(a).for_each(|(o, &a)| *o = f(a, b)),
        (Arg::Slice(a), Arg::Slice(b)) => out
            .iter_mut()
            .zip(a.iter().zip(b))
            .for_each(|(o, (&a, &b))| *o = f(a, b)),
    }
}

/// Evaluates `program` for one block of samples. On return `vals` holds the one result and,
/// if it is a buffer, the result is in the first `xc.len()` values of `scratch`.
fn run_block(
    program: &[Op],
    xc: &[f64],
    z: f64,
    scratch: &mut [f64],
    chunk: usize,
    vals: &mut Vec<Val>,
) {
    for op in program {
        match *op {
            Op::Const(c) => vals.push(Val::Scalar(c)),
            Op::X => vals.push(Val::X),
            Op::Z => vals.push(Val::Scalar(z)),
            Op::Unary(u) => {
                let p = vals.len() - 1;
                match vals[p] {
                    Val::Scalar(v) => vals[p] = Val::Scalar(u.apply(v)),
                    v => {
                        let (out, upper) = split(scratch, chunk, p, xc.len());
                        u.apply_row(out, arg(v, p, p, xc, upper, chunk));
                        vals[p] = Val::Buffer;
                    }
                }
            }
            Op::Binary(b) => {
                let p = vals.len() - 2;
                let (l, r) = (vals[p], vals[p + 1]);
                vals.truncate(p + 1);
                vals[p] = match (l, r) {
                    (Val::Scalar(l), Val::Scalar(r)) => Val::Scalar(b.apply(l, r)),
                    _ => {
                        let (out, upper) = split(scratch, chunk, p, xc.len());
                        let (a, b2) = (
                            arg(l, p, p, xc, upper, chunk),
                            arg(r, p + 1, p, xc, upper, chunk),
                        );
                        b.apply_row(out, a, b2);
                        Val::Buffer
                    }
                };
            }
            Op::Max(k) | Op::Min(k) => {
                let (init, step): (f64, fn(f64, f64) -> f64) = match op {
                    Op::Max(_) => (f64::NEG_INFINITY, max_step),
                    _ => (f64::INFINITY, min_step),
                };
                let p = vals.len() - k;
                // Leading scalar arguments fold to a scalar; from the first varying one on,
                // the accumulator is buffer p. Either way the steps are meval's, in its order.
                let mut acc = Val::Scalar(init);
                for (q, &v) in vals.iter().enumerate().skip(p) {
                    acc = match (acc, v) {
                        (Val::Scalar(a), Val::Scalar(s)) => Val::Scalar(step(a, s)),
                        (acc, v) => {
                            let (out, upper) = split(scratch, chunk, p, xc.len());
                            let a = match acc {
                                Val::Scalar(a) => Arg::Const(a),
                                _ => Arg::Out,
                            };
                            fold_row(out, a, arg(v, q, p, xc, upper, chunk), *op);
                            Val::Buffer
                        }
                    };
                }
                vals.truncate(p + 1);
                vals[p] = acc;
            }
        }
    }
}

/// Buffer p of a block of n samples, mutably (the result), and everything above it readable
/// (the operands).
fn split(scratch: &mut [f64], chunk: usize, p: usize, n: usize) -> (&mut [f64], &[f64]) {
    let (lower, upper) = scratch.split_at_mut((p + 1) * chunk);
    (&mut lower[p * chunk..p * chunk + n], upper)
}

/// The operand for stack value `v` at position q of an operation whose result goes to
/// buffer p; `upper` is the scratch space above buffer p.
fn arg<'a>(v: Val, q: usize, p: usize, xc: &'a [f64], upper: &'a [f64], chunk: usize) -> Arg<'a> {
    match v {
        Val::Scalar(c) => Arg::Const(c),
        Val::X => Arg::Slice(xc),
        Val::Buffer if q == p => Arg::Out,
        Val::Buffer => {
            let start = (q - p - 1) * chunk;
            Arg::Slice(&upper[start..start + xc.len()])
        }
    }
}

fn fold_row(out: &mut [f64], acc: Arg<'_>, v: Arg<'_>, op: Op) {
    match op {
        Op::Max(_) => zip_row(out, acc, v, max_step),
        _ => zip_row(out, acc, v, min_step),
    }
}

// ---------------------------------------------------------------------------------------
// Input handling and error messages

fn expression_error(input: &str, message: String, byte: usize) -> Error {
    Error::Expression {
        message,
        input: input.to_string(),
        column: char_column(input, byte),
    }
}

/// The 0-based character column of byte offset `byte` of `s`.
fn char_column(s: &str, byte: usize) -> usize {
    let mut byte = byte.min(s.len());
    while !s.is_char_boundary(byte) {
        byte -= 1;
    }
    s[..byte].chars().count()
}

/// Trims `input` and drops a leading `y =`. Returns the byte offset of the expression in
/// `input` and the expression, which is not blank.
fn strip_input(input: &str) -> Result<(usize, &str)> {
    let trimmed = input.trim();
    let lead = input.len() - input.trim_start().len();
    let mut src = trimmed;
    if let Some(rest) = trimmed.strip_prefix('y') {
        if let Some(rest) = rest.trim_start().strip_prefix('=') {
            src = rest.trim_start();
        }
    }
    // `src` is a suffix of `trimmed`, which starts at `lead`.
    let offset = lead + trimmed.len() - src.len();
    if src.is_empty() {
        // meval panics on blank input, so this must be caught before it sees it.
        let byte = if trimmed.is_empty() { 0 } else { offset };
        return Err(expression_error(
            input,
            "the expression is empty".to_string(),
            byte,
        ));
    }
    Ok((offset, src))
}

fn is_space(b: u8) -> bool {
    // The whitespace meval's tokenizer skips.
    matches!(b, b' ' | b'\t' | b'\r' | b'\n')
}

fn skip_space(b: &[u8], mut pos: usize) -> usize {
    while b.get(pos).copied().is_some_and(is_space) {
        pos += 1;
    }
    pos
}

fn skip_digits(b: &[u8], mut pos: usize) -> usize {
    while b.get(pos).is_some_and(u8::is_ascii_digit) {
        pos += 1;
    }
    pos
}

fn scan_ident(b: &[u8], mut pos: usize) -> usize {
    while b
        .get(pos)
        .is_some_and(|c| c.is_ascii_alphanumeric() || *c == b'_')
    {
        pos += 1;
    }
    pos
}

/// Scans a number the way meval does: digits, optionally `.` and digits, optionally an
/// exponent. Returns the end, or Err(position of the `e`) if the exponent has no digits,
/// which makes meval reject the whole number.
fn scan_number(b: &[u8], pos: usize) -> std::result::Result<usize, usize> {
    let mut pos = skip_digits(b, pos);
    if b.get(pos) == Some(&b'.') {
        pos = skip_digits(b, pos + 1);
    }
    if matches!(b.get(pos), Some(b'e' | b'E')) {
        let mut q = pos + 1;
        if matches!(b.get(q), Some(b'+' | b'-')) {
            q += 1;
        }
        let end = skip_digits(b, q);
        if end == q {
            return Err(pos);
        }
        pos = end;
    }
    Ok(pos)
}

/// Byte offset in `src` where each token starts. meval does not report positions of tokens,
/// so the (successfully tokenized) source is walked again in step with the tokens.
fn token_starts(src: &str, tokens: &[Token]) -> Vec<usize> {
    let b = src.as_bytes();
    let mut pos = 0;
    let mut starts = Vec::with_capacity(tokens.len());
    for t in tokens {
        pos = skip_space(b, pos);
        starts.push(pos.min(b.len()));
        pos = match t {
            Token::Number(_) => scan_number(b, pos).unwrap_or(pos + 1),
            Token::Var(_) => scan_ident(b, pos),
            Token::Func(..) => skip_space(b, scan_ident(b, pos)) + 1,
            _ => pos + 1,
        };
    }
    starts
}

fn plural(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

/// Message and byte position in `src` for a tokenizer error.
fn describe_parse_error(src: &str, e: &ParseError) -> (String, usize) {
    match *e {
        ParseError::MissingRParen(n) => (
            format!(
                "missing {}",
                plural(
                    usize::try_from(n).unwrap_or(0),
                    "closing parenthesis",
                    "closing parentheses"
                )
            ),
            src.len(),
        ),
        ParseError::MissingArgument => ("missing operand at the end".to_string(), src.len()),
        ParseError::UnexpectedToken(byte) => describe_unexpected(src, byte),
    }
}

fn describe_unexpected(src: &str, byte: usize) -> (String, usize) {
    let Some(c) = src.get(byte..).and_then(|s| s.chars().next()) else {
        return ("unexpected end of expression".to_string(), src.len());
    };
    let before = src[..byte].trim_end_matches(|c: char| c.is_ascii() && is_space(c as u8));
    let prev = before.chars().next_back();
    // meval expects an operand at the start and after an operator, `(` or `,`; everywhere
    // else it expects an operator, `)` or `,`.
    let wants_operand = prev.is_none_or(|p| "+-*/%^(,".contains(p));
    let message = if wants_operand {
        match c {
            '0'..='9' => {
                if let Err(e_pos) = scan_number(src.as_bytes(), byte) {
                    let number = &src[byte..=e_pos];
                    let mantissa = &src[byte..e_pos];
                    let hint = if number.ends_with('e') {
                        format!(" (write `{mantissa}*e` to multiply by e)")
                    } else {
                        String::new()
                    };
                    return (
                        format!("number `{number}` has no digits in its exponent{hint}"),
                        e_pos,
                    );
                }
                format!("unexpected character {}", show_char(c))
            }
            ')' | ',' | '*' | '/' | '%' | '^' => format!("missing operand before `{c}`"),
            '.' => "unexpected character `.`: write numbers like 0.5, not .5".to_string(),
            _ => format!("unexpected character {}", show_char(c)),
        }
    } else {
        match c {
            ')' => "unmatched closing parenthesis".to_string(),
            ',' => "unexpected comma: commas only separate function arguments".to_string(),
            c if c.is_ascii_alphanumeric() || c == '_' || c == '(' => {
                let word_start = before
                    .rfind(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                    .map_or(0, |i| i + 1);
                let word = &before[word_start..];
                let b = src.as_bytes();
                let next_end = match c {
                    '(' => byte + 1,
                    '0'..='9' => scan_number(b, byte).unwrap_or(byte + 1),
                    _ => scan_ident(b, byte),
                };
                let next = &src[byte..next_end];
                if is_function(word) {
                    format!("missing `(` after the function `{word}`: write {word}(...)")
                } else {
                    format!(
                        "missing operator before `{next}`: implicit multiplication is not \
                         supported, write `*`"
                    )
                }
            }
            _ => format!("unexpected character {}", show_char(c)),
        }
    };
    (message, byte)
}

/// A character for a message: quoted, or as a code point if it would not be visible.
fn show_char(c: char) -> String {
    if c.is_whitespace() || c.is_control() {
        format!("U+{:04X}", u32::from(c))
    } else {
        format!("`{c}`")
    }
}

/// Message and token index (if any) for a shunting-yard error.
fn describe_rpn_error(e: &RPNError) -> (String, Option<usize>) {
    match *e {
        RPNError::MismatchedLParen(i) => ("unmatched opening parenthesis".to_string(), Some(i)),
        RPNError::MismatchedRParen(i) => ("unmatched closing parenthesis".to_string(), Some(i)),
        RPNError::UnexpectedComma(i) => (
            "unexpected comma: commas only separate function arguments".to_string(),
            Some(i),
        ),
        // Its index counts RPN output tokens, not input tokens, so it has no usable position.
        RPNError::NotEnoughOperands(_) => ("missing operand".to_string(), None),
        RPNError::TooManyOperands => (
            "too many operands: an operator is missing".to_string(),
            None,
        ),
    }
}

const VARIABLES: &[&str] = &["x", "z", "pi", "e"];

fn is_function(name: &str) -> bool {
    Unary::from_name(name).is_some() || matches!(name, "atan2" | "max" | "min")
}

fn all_functions() -> impl Iterator<Item = &'static str> {
    UNARY_NAMES.iter().copied().chain(["atan2", "max", "min"])
}

fn check_variable(name: &str) -> Option<String> {
    if VARIABLES.contains(&name) {
        return None;
    }
    let hint = if name == "y" {
        Some("y is the result; write f(x, z)".to_string())
    } else if is_function(name) {
        Some(format!("`{name}` is a function: write {name}(...)"))
    } else {
        VARIABLES
            .iter()
            .find(|v| v.eq_ignore_ascii_case(name))
            .map(|v| format!("did you mean `{v}`?"))
            .or_else(|| Some("the variables are x and z, the constants pi and e".to_string()))
    };
    Some(with_hint(format!("unknown variable `{name}`"), hint))
}

fn check_function(name: &str, args: usize) -> Option<String> {
    let wanted = match name {
        "atan2" => 2,
        "max" | "min" => {
            return (args == 0).then(|| format!("`{name}` takes at least 1 argument, got 0"));
        }
        _ if Unary::from_name(name).is_some() => 1,
        _ => {
            return Some(with_hint(
                format!("unknown function `{name}`"),
                function_hint(name),
            ))
        }
    };
    (args != wanted).then(|| {
        format!(
            "`{name}` takes {}, got {args}",
            plural(wanted, "argument", "arguments")
        )
    })
}

fn with_hint(message: String, hint: Option<String>) -> String {
    match hint {
        Some(hint) => format!("{message}: {hint}"),
        None => message,
    }
}

fn function_hint(name: &str) -> Option<String> {
    let lower = name.to_ascii_lowercase();
    let alias = match lower.as_str() {
        "log" => Some("did you mean `ln`?"),
        "log10" | "lg" => Some("write ln(x)/ln(10)"),
        "log2" => Some("write ln(x)/ln(2)"),
        "pow" => Some("write a^b"),
        "mod" | "fmod" => Some("write a % b"),
        "hypot" => Some("write sqrt(a^2 + b^2)"),
        "sign" | "sgn" => Some("did you mean `signum`?"),
        "arcsin" => Some("did you mean `asin`?"),
        "arccos" => Some("did you mean `acos`?"),
        "arctan" => Some("did you mean `atan`?"),
        "x" | "z" | "pi" | "e" => {
            return Some(format!(
                "`{name}` is not a function; write `{name}*(...)` to multiply"
            ))
        }
        _ => None,
    };
    if let Some(alias) = alias {
        return Some(alias.to_string());
    }
    if let Some(f) = all_functions().find(|f| *f == lower) {
        return Some(format!("did you mean `{f}`?"));
    }
    let close: Vec<&str> = all_functions()
        .filter(|f| {
            let limit = if f.len().min(lower.len()) >= 5 { 2 } else { 1 };
            edit_distance(f, &lower) <= limit
        })
        .collect();
    match close.as_slice() {
        [] => None,
        [one] => Some(format!("did you mean `{one}`?")),
        many => Some(format!("did you mean one of `{}`?", many.join("`, `"))),
    }
}

/// Levenshtein distance of two short ASCII names.
fn edit_distance(a: &str, b: &str) -> usize {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, &ca) in a.iter().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let substitution = diagonal + usize::from(ca != cb);
            diagonal = row[j + 1];
            row[j + 1] = substitution.min(row[j] + 1).min(row[j + 1] + 1);
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{E, PI};
    use std::str::FromStr;

    /// The message and column of the error `input` gives.
    fn err(input: &str) -> (String, usize) {
        match Expression::parse(input) {
            Err(Error::Expression {
                message,
                input: typed,
                column,
            }) => {
                assert_eq!(typed, input, "the error must carry the input as typed");
                (message, column)
            }
            Err(other) => panic!("{input:?}: unexpected error kind {other:?}"),
            Ok(e) => panic!("{input:?}: parsed as {e:?}"),
        }
    }

    fn parse(input: &str) -> Expression {
        Expression::parse(input).unwrap_or_else(|e| panic!("{input:?}: {e}"))
    }

    fn meval_fn(src: &str) -> impl Fn(f64, f64) -> f64 {
        meval::Expr::from_str(src)
            .and_then(|e| e.bind2("x", "z"))
            .unwrap_or_else(|e| panic!("meval rejects {src:?}: {e}"))
    }

    fn same(a: f64, b: f64) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    /// [`same`], except that 0 and −0 count as equal: against meval, whose max/min leave
    /// the sign of a zero tie unspecified (module doc).
    fn same_but_zero_sign(a: f64, b: f64) -> bool {
        same(a, b) || (a == 0.0 && b == 0.0)
    }

    /// eval and eval_row (with x at every position of a row) agree bit for bit, with meval
    /// whose max and min decide zero ties as ours do too, and with meval itself up to the
    /// sign of a zero.
    fn assert_matches_meval(src: &str, points: &[(f64, f64)]) {
        let ours = parse(src);
        let theirs = meval_fn(src);
        let tied = meval_with_zero_ties(src).expect("meval accepts it");
        let xs: Vec<f64> = points.iter().map(|p| p.0).collect();
        let mut row = Vec::new();
        for &(x, z) in points {
            let (a, b) = (ours.eval(x, z), theirs(x, z));
            let t = tied(x, z);
            assert!(
                same(a, t),
                "{src} at ({x}, {z}): ours {a:?}, meval tied {t:?}"
            );
            assert!(
                same_but_zero_sign(a, b),
                "{src} at ({x}, {z}): ours {a:?}, meval {b:?}"
            );
            ours.eval_row(&xs, z, &mut row);
            assert_eq!(row.len(), xs.len());
            for (&xi, &r) in xs.iter().zip(&row) {
                let s = ours.eval(xi, z);
                assert!(same(r, s), "{src} row at ({xi}, {z}): {r:?} vs eval {s:?}");
            }
        }
    }

    const POINTS: &[(f64, f64)] = &[
        (0.0, 0.0),
        (-0.0, 0.0),
        (0.0, -0.0),
        (1.0, 2.0),
        (-1.5, 0.25),
        (0.5, -0.5),
        (3.0, -7.0),
        (1e300, -1e300),
        (1e-310, 2.0),
        (f64::NAN, 1.0),
        (1.0, f64::NAN),
        (f64::INFINITY, f64::NEG_INFINITY),
        (-2.0, 10.0),
    ];

    #[test]
    fn has_the_required_traits() {
        fn check<T: Send + Sync + Clone + std::fmt::Debug>() {}
        check::<Expression>();
    }

    #[test]
    fn blank_input_is_rejected() {
        let empty = "the expression is empty".to_string();
        assert_eq!(err(""), (empty.clone(), 0));
        assert_eq!(err("   "), (empty.clone(), 0));
        assert_eq!(err("\t\n \u{3000}"), (empty.clone(), 0));
        assert_eq!(err("y ="), (empty.clone(), 3));
        assert_eq!(err("y="), (empty.clone(), 2));
        assert_eq!(err("  y =   "), (empty, 5));
    }

    #[test]
    fn unknown_variables_are_reported_at_their_first_occurrence() {
        assert_eq!(
            err("x+y"),
            (
                "unknown variable `y`: y is the result; write f(x, z)".to_string(),
                2
            )
        );
        assert_eq!(
            err("x + q"),
            (
                "unknown variable `q`: the variables are x and z, the constants pi and e"
                    .to_string(),
                4
            )
        );
        // The column counts from the input as typed, prefix included.
        assert_eq!(err("  y = x + qq * qq").1, 10);
        // Not the `q` inside `sqrt`: the first whole identifier `q`.
        assert_eq!(err("sqrt(x) + z + q").1, 14);
        assert_eq!(
            err("zq + q").0,
            "unknown variable `zq`: the variables are x and z, the constants pi and e"
        );
        assert_eq!(err("X").0, "unknown variable `X`: did you mean `x`?");
        assert_eq!(err("2*PI").0, "unknown variable `PI`: did you mean `pi`?");
        assert_eq!(
            err("sin + 1").0,
            "unknown variable `sin`: `sin` is a function: write sin(...)"
        );
        // Characters, not bytes: U+3000 is a 3-byte space that trim removes.
        assert_eq!(err("\u{3000}y = q").1, 5);
    }

    #[test]
    fn unknown_functions_are_reported_with_suggestions() {
        assert_eq!(
            err("log(x)"),
            ("unknown function `log`: did you mean `ln`?".to_string(), 0)
        );
        assert_eq!(err("x + foo(z)"), ("unknown function `foo`".to_string(), 4));
        assert_eq!(
            err("Sin(x)").0,
            "unknown function `Sin`: did you mean `sin`?"
        );
        assert_eq!(
            err("sinn(x)").0,
            "unknown function `sinn`: did you mean one of `sin`, `sinh`?"
        );
        assert_eq!(err("pow(x, 2)").0, "unknown function `pow`: write a^b");
        assert_eq!(
            err("x (z)"),
            (
                "unknown function `x`: `x` is not a function; write `x*(...)` to multiply"
                    .to_string(),
                0
            )
        );
    }

    #[test]
    fn wrong_argument_counts_are_reported_at_the_function() {
        assert_eq!(
            err("atan2(x)"),
            ("`atan2` takes 2 arguments, got 1".to_string(), 0)
        );
        assert_eq!(
            err("x + sin(x, z)"),
            ("`sin` takes 1 argument, got 2".to_string(), 4)
        );
        assert_eq!(
            err("atan2(x, z, 1)"),
            ("`atan2` takes 2 arguments, got 3".to_string(), 0)
        );
        // The outer call is reported even though meval finishes the inner one first.
        assert_eq!(err("sin(1, atan2(x))").0, "`sin` takes 1 argument, got 2");
    }

    #[test]
    fn unbalanced_parentheses() {
        assert_eq!(
            err("(x+1"),
            ("missing 1 closing parenthesis".to_string(), 4)
        );
        assert_eq!(
            err("sin((x  "),
            ("missing 2 closing parentheses".to_string(), 6)
        );
        assert_eq!(
            err("x+1)"),
            ("unmatched closing parenthesis".to_string(), 3)
        );
        assert_eq!(
            err("(x))*2"),
            ("unmatched closing parenthesis".to_string(), 3)
        );
        assert_eq!(err("()"), ("missing operand before `)`".to_string(), 1));
        assert_eq!(err("max()"), ("missing operand before `)`".to_string(), 4));
    }

    #[test]
    fn syntax_errors() {
        assert_eq!(
            err("2x"),
            (
                "missing operator before `x`: implicit multiplication is not supported, \
                 write `*`"
                    .to_string(),
                1
            )
        );
        assert_eq!(err("(x)(z)").1, 3);
        assert_eq!(err("x+"), ("missing operand at the end".to_string(), 2));
        assert_eq!(
            err("y = x *   "),
            ("missing operand at the end".to_string(), 7)
        );
        assert_eq!(err("sin("), ("missing operand at the end".to_string(), 4));
        assert_eq!(err("*x"), ("missing operand before `*`".to_string(), 0));
        assert_eq!(err("x+*z"), ("missing operand before `*`".to_string(), 2));
        assert_eq!(
            err("max(x,,z)"),
            ("missing operand before `,`".to_string(), 6)
        );
        assert_eq!(
            err("x, z"),
            (
                "unexpected comma: commas only separate function arguments".to_string(),
                1
            )
        );
        assert_eq!(
            err("sin x"),
            (
                "missing `(` after the function `sin`: write sin(...)".to_string(),
                4
            )
        );
        assert_eq!(
            err("2e + x"),
            (
                "number `2e` has no digits in its exponent (write `2*e` to multiply by e)"
                    .to_string(),
                1
            )
        );
        assert_eq!(
            err("x * 1.5E+"),
            ("number `1.5E` has no digits in its exponent".to_string(), 7)
        );
        assert_eq!(
            err(".5"),
            (
                "unexpected character `.`: write numbers like 0.5, not .5".to_string(),
                0
            )
        );
        assert_eq!(err("x = 2"), ("unexpected character `=`".to_string(), 2));
        assert_eq!(err("y == x"), ("unexpected character `=`".to_string(), 3));
        assert_eq!(err("x × z"), ("unexpected character `×`".to_string(), 2));
        assert_eq!(err("é"), ("unexpected character `é`".to_string(), 0));
        assert_eq!(
            err("x\u{a0}+ z"),
            ("unexpected character U+00A0".to_string(), 1)
        );
        assert_eq!(
            err("x\u{0b}+ z"),
            ("unexpected character U+000B".to_string(), 1)
        );
        assert_eq!(
            err("3 sin(x) + 1"),
            (
                "missing operator before `sin`: implicit multiplication is not supported, \
                 write `*`"
                    .to_string(),
                2
            )
        );
        assert_eq!(
            err("x^2 1.5e3").0,
            "missing operator before `1.5e3`: implicit multiplication is not supported, write `*`"
        );
    }

    #[test]
    fn limits() {
        let too_long = format!("{}x", "x+".repeat(MAX_EXPRESSION_CHARS / 2));
        assert_eq!(
            err(&too_long),
            (
                "the expression is longer than 10000 characters".to_string(),
                MAX_EXPRESSION_CHARS
            )
        );
        let parens = "(".repeat(100_000);
        assert_eq!(
            err(&parens).0,
            "the expression is longer than 10000 characters"
        );
        // Padding does not count.
        let padded = format!("  {}x  ", "x+".repeat(MAX_EXPRESSION_CHARS / 2 - 1));
        parse(&padded);

        // Right-associative powers keep every operand on the stack.
        let deep = format!("{}x", "x^".repeat(MAX_STACK_DEPTH));
        assert_eq!(
            err(&deep),
            (
                "expression is nested too deeply (more than 1000 levels)".to_string(),
                2 * MAX_STACK_DEPTH
            )
        );
        let deepest = format!("{}x", "z^".repeat(MAX_STACK_DEPTH - 1));
        assert_matches_meval(&deepest, &[(1.0, 1.0), (0.5, 1.0001)]);
        // Parentheses alone do not deepen the stack.
        let nested = format!("{}x{}", "(".repeat(4000), ")".repeat(4000));
        assert_eq!(parse(&nested).eval(2.0, 0.0), 2.0);
        let nested = format!("{}x", "-(".repeat(3000)) + &")".repeat(3000);
        assert_eq!(parse(&nested).eval(2.0, 0.0), 2.0);
    }

    #[test]
    fn errors_display_a_caret() {
        let e = Expression::parse("x + q").unwrap_err().to_string();
        assert!(e.ends_with("\n  x + q\n      ^"), "{e}");
    }

    #[test]
    fn source_drops_prefix_and_padding() {
        assert_eq!(parse("  y = x + z \n").source(), "x + z");
        assert_eq!(parse("y=x").source(), "x");
        assert_eq!(parse("x").source(), "x");
    }

    #[test]
    fn values_and_precedence() {
        let v = |src: &str, x: f64, z: f64| parse(src).eval(x, z);
        assert_eq!(v("y = x^2 + z", 3.0, 1.0), 10.0);
        assert_eq!(v("-x^2", 3.0, 0.0), -9.0);
        assert_eq!(v("2^3^2", 0.0, 0.0), 512.0);
        assert_eq!(v("2^-1", 0.0, 0.0), 0.5);
        assert_eq!(v("-2^2", 0.0, 0.0), -4.0);
        assert_eq!(v("1 - 2 - 3", 0.0, 0.0), -4.0);
        assert_eq!(v("12 / 3 / 2", 0.0, 0.0), 2.0);
        assert_eq!(v("1 + 2 * 3", 0.0, 0.0), 7.0);
        assert_eq!(v("--x", 5.0, 0.0), 5.0);
        assert_eq!(v("+x - +z", 5.0, 1.0), 4.0);
        assert_eq!(v("-7 % 3", 0.0, 0.0), -1.0);
        assert_eq!(v("5.5 % 2", 0.0, 0.0), 1.5);
        assert_eq!(v("pi", 0.0, 0.0), PI);
        assert_eq!(v("e", 0.0, 0.0), E);
        assert_eq!(v("2e3 + 1.5E-1 + 2.", 0.0, 0.0), 2002.15);
        assert_eq!(v("1e999", 0.0, 0.0), f64::INFINITY);
        assert_eq!(v("x\n*\tz", 3.0, 4.0), 12.0);
        assert_eq!(v("sin (x)", 1.0, 0.0), 1f64.sin());
        assert!(v("sqrt(x)", -1.0, 0.0).is_nan());
        assert_eq!(v("1/x", 0.0, 0.0), f64::INFINITY);
        // meval folds max/min from -inf/+inf with f64::max/min, which skip NaN.
        assert_eq!(v("max(x)", f64::NAN, 0.0), f64::NEG_INFINITY);
        assert_eq!(v("min(x)", f64::NAN, 0.0), f64::INFINITY);
        assert_eq!(v("max(x, z, 2)", f64::NAN, 1.0), 2.0);
    }

    #[test]
    fn every_builtin_matches_std_and_meval() {
        let pts = [
            -2.5,
            -1.0,
            -0.5,
            -0.0,
            0.0,
            0.3,
            0.5,
            1.0,
            1.5,
            2.5,
            10.0,
            f64::NAN,
        ];
        for name in UNARY_NAMES {
            let e = parse(&format!("{name}(x)"));
            let f = Unary::from_name(name).unwrap();
            for &x in &pts {
                assert!(same(e.eval(x, 0.0), f.apply(x)), "{name}({x})");
            }
        }
        assert_eq!(parse("round(x)").eval(2.5, 0.0), 3.0);
        assert_eq!(parse("round(x)").eval(-2.5, 0.0), -3.0);
        assert_eq!(parse("signum(x)").eval(-0.0, 0.0), -1.0);
        assert_eq!(parse("atan2(x, z)").eval(1.0, -1.0), 1f64.atan2(-1.0));
        assert_eq!(parse("max(x, z, 3)").eval(1.0, 5.0), 5.0);
        assert_eq!(parse("min(x, z, 3)").eval(1.0, 5.0), 1.0);
        let points: Vec<(f64, f64)> = pts.iter().flat_map(|&x| pts.map(|z| (x, z))).collect();
        let mut sources: Vec<String> = UNARY_NAMES
            .iter()
            .flat_map(|f| {
                [
                    format!("{f}(x)"),
                    format!("{f}(z * 0.5)"),
                    format!("{f}(-1.5)"),
                ]
            })
            .collect();
        sources.extend(
            [
                "atan2(x, z)",
                "atan2(z, 1)",
                "max(x)",
                "min(z)",
                "max(x, z)",
                "min(x, z)",
                "max(z, x, 0)",
                "min(0, x, z, -0)",
                "max(-0, 0, x)",
                "min(1, 2, z, x)",
            ]
            .map(String::from),
        );
        for src in &sources {
            assert_matches_meval(src, &points);
        }
    }

    #[test]
    fn matches_meval_on_examples() {
        for src in [
            "x^2 + z",
            "-x^2",
            "2^3^2",
            "sin(x)*cos(z) + exp(-(x^2+z^2))",
            "x % z",
            "z % x - x / z",
            "x^z",
            "(x + z)^-0.5",
            "sqrt(x^2 + z^2)",
            "1 / (1 + x^2 + z^2)",
            "pi * e * x",
            "atan2(z, x) * max(x, z, pi)",
            "-sin(pi * x)^2 / min(1, z)",
            "cos(z) * 2 + z * 3",
            "max(1, 2, z)",
            "floor(x) + ceil(z) + round(x * z) + signum(x - z)",
            "tanh(x) + asinh(z) - acosh(x) + atanh(z / 10)",
            "1e999 * x",
            "1e999 - 1e999 + x",
        ] {
            assert_matches_meval(src, POINTS);
        }
    }

    #[test]
    fn constants_are_folded() {
        let e = parse("2^3^2 + sin(pi) * max(1, e) - -1");
        assert_eq!(e.program.len(), 1);
        assert_eq!(e.depth, 1);
        let e = parse("x * (2 + 3)");
        assert_eq!(
            e.program,
            vec![Op::X, Op::Const(5.0), Op::Binary(Binary::Mul)]
        );
    }

    #[test]
    fn eval_row_handles_rows_of_any_length() {
        let e = parse("sin(x)*cos(z) + exp(-(x^2+z^2)) + max(x, z, 1)");
        let mut out = vec![7.0; 3];
        e.eval_row(&[], 1.0, &mut out);
        assert!(out.is_empty());
        for n in [1, 15, 16, 255, 256, 257, 1000] {
            let xs: Vec<f64> = (0..n).map(|i| i as f64 * 0.01 - 3.0).collect();
            e.eval_row(&xs, 0.75, &mut out);
            assert_eq!(out.len(), n);
            for (&x, &y) in xs.iter().zip(&out) {
                assert_eq!(y.to_bits(), e.eval(x, 0.75).to_bits());
            }
        }
        // Results that do not depend on x, or are x itself.
        for src in ["z * 2", "x", "3"] {
            let e = parse(src);
            e.eval_row(&[1.0, 2.0], 5.0, &mut out);
            assert_eq!(out, vec![e.eval(1.0, 5.0), e.eval(2.0, 5.0)]);
        }
    }

    /// eval and eval_row at every point, with the x of each point at every position of a
    /// row long enough to span several blocks.
    fn eval_and_rows(e: &Expression, x: f64, z: f64) -> Vec<f64> {
        let mut out = vec![e.eval(x, z)];
        let mut row = Vec::new();
        for n in [1, 17, 300] {
            let xs: Vec<f64> = (0..n)
                .map(|i| if i % 7 == n % 7 { x } else { 0.5 })
                .collect();
            e.eval_row(&xs, z, &mut row);
            out.extend(
                xs.iter()
                    .zip(&row)
                    .filter(|p| p.0.to_bits() == x.to_bits())
                    .map(|p| *p.1),
            );
        }
        out
    }

    /// A tie of 0 and −0 in max/min gives +0 for max and −0 for min, whichever comes first,
    /// folded at compile time or not, in eval and in eval_row alike (f64::max/min may return
    /// either zero; regressions/expr in the fuzz crate).
    #[test]
    fn zero_ties_in_max_and_min_are_decided() {
        let (pos, neg) = (0f64.to_bits(), (-0f64).to_bits());
        let ninf = f64::NEG_INFINITY;
        for (src, x, z, want) in [
            // x^z = (−inf)^−1 = −0: the fuzzers' two findings.
            ("max(x,0,x^z,0,z)", ninf, -1.0, pos),
            ("max(x,0,x^z,-2)", ninf, -1.0, pos),
            ("max(x^z,0)", ninf, -1.0, pos),
            ("min(-x,0,x^z)", ninf, -1.0, neg),
            ("min(-x,x^z,0)", ninf, -1.0, neg),
            ("max(x, 0)", -0.0, 0.0, pos),
            ("max(0, x)", -0.0, 0.0, pos),
            ("max(x, -0)", 0.0, 0.0, pos),
            ("max(x, -0)", -0.0, 0.0, neg),
            ("max(x, z)", -0.0, 0.0, pos),
            ("max(z, x)", -0.0, 0.0, pos),
            ("min(x, 0)", -0.0, 0.0, neg),
            ("min(x, -0)", 0.0, 0.0, neg),
            ("min(z, x)", 0.0, -0.0, neg),
            ("min(x, z, 1)", 0.0, 0.0, pos),
            // Folded constants.
            ("max(0, -0) + x", 0.0, 0.0, pos),
            ("max(-0, 0) * 1", 0.0, 0.0, pos),
            ("min(0, -0)", 0.0, 0.0, neg),
            ("min(-0, 0, 1)", 0.0, 0.0, neg),
        ] {
            let e = parse(src);
            for v in eval_and_rows(&e, x, z) {
                assert_eq!(
                    v.to_bits(),
                    want,
                    "{src} at ({x:?}, {z:?}): {v:?}, want {:?}",
                    f64::from_bits(want)
                );
            }
        }
        // NaN is skipped as meval skips it, whatever the zeros around it.
        for src in ["max(x, z, -0)", "max(-0, x, z)"] {
            for v in eval_and_rows(&parse(src), f64::NAN, 0.0) {
                assert_eq!(v.to_bits(), pos, "{src}: {v:?}");
            }
        }
    }

    /// Expressions full of max/min over zeros of both signs and values that become them.
    fn zero_tie_strategy() -> BoxedStrategy<String> {
        let arg = prop::sample::select(vec![
            "x",
            "z",
            "0",
            "-0",
            "-x",
            "x^z",
            "z^x",
            "x*0",
            "-z*0",
            "0/x",
            "1/x",
            "x-x",
            "-(x-x)",
            "max(x, -0)",
            "min(z, 0)",
        ]);
        (
            prop::sample::select(vec!["max", "min"]),
            prop::collection::vec(arg, 1..=6),
            prop::sample::select(vec!["", "-", "1/"]),
        )
            .prop_map(|(f, args, pre)| format!("{pre}{f}({})", args.join(", ")))
            .boxed()
    }

    fn leaf_strategy() -> BoxedStrategy<String> {
        prop_oneof![
            Just("x".to_string()),
            Just("z".to_string()),
            Just("pi".to_string()),
            Just("e".to_string()),
            (0u32..20).prop_map(|n| n.to_string()),
            prop::sample::select(vec!["0.5", "2.5", "1e3", "1e308", "1e-300", "2.", "1e999"])
                .prop_map(String::from),
        ]
        .boxed()
    }

    /// Expressions of the grammar up to `depth` levels, written with or without redundant
    /// parentheses so that meval's precedence rules decide the structure.
    fn expression_of_depth(depth: u32) -> BoxedStrategy<String> {
        if depth == 0 {
            return leaf_strategy();
        }
        let inner = expression_of_depth(depth - 1);
        let composite = prop_oneof![
            3 => (
                inner.clone(),
                prop::sample::select(vec!["+", "-", "*", "/", "%", "^"]),
                inner.clone(),
                any::<bool>()
            )
                .prop_map(|(a, op, b, paren)| if paren {
                    format!("({a} {op} {b})")
                } else {
                    format!("{a}{op}{b}")
                }),
            1 => inner.clone().prop_map(|a| format!("-{a}")),
            1 => inner.clone().prop_map(|a| format!("+{a}")),
            2 => (prop::sample::select(UNARY_NAMES), inner.clone())
                .prop_map(|(f, a)| format!("{f}({a})")),
            1 => (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("atan2({a}, {b})")),
            1 => (
                prop::sample::select(vec!["max", "min"]),
                prop::collection::vec(inner.clone(), 1..=3)
            )
                .prop_map(|(f, args)| format!("{f}({})", args.join(", "))),
            1 => inner.prop_map(|a| format!("({a})")),
        ];
        prop_oneof![1 => leaf_strategy(), 4 => composite].boxed()
    }

    fn expression_strategy() -> BoxedStrategy<String> {
        (1u32..=6).prop_flat_map(expression_of_depth).boxed()
    }

    fn junk_strategy() -> impl Strategy<Value = String> {
        let piece = prop::sample::select(vec![
            "x", "z", "e", "pi", "2", "0.5", "1e3", "3e", "+", "-", "*", "/", "%", "^", "(", ")",
            ",", "sin(", "sin", "max(", "min(", "atan2(", "abs (", "q", "y", "=", ".", "é",
        ]);
        let gap = prop::sample::select(vec!["", "", "", " ", "\t", "\n"]);
        // A valid expression with one piece inserted or one character deleted.
        let near_miss = (
            expression_strategy(),
            any::<prop::sample::Index>(),
            piece.clone(),
            any::<bool>(),
        )
            .prop_map(|(src, at, piece, insert)| {
                let mut chars: Vec<char> = src.chars().collect();
                let i = at.index(chars.len() + 1);
                if insert || i == chars.len() {
                    chars.splice(i..i, piece.chars());
                } else {
                    chars.remove(i);
                }
                chars.into_iter().collect::<String>()
            });
        prop_oneof![
            near_miss,
            prop::collection::vec((piece, gap), 0..14)
                .prop_map(|v| v.into_iter().flat_map(|(p, g)| [p, g]).collect::<String>()),
            "[xzey =0-9.+*/%^(),\t\n-]{0,12}",
        ]
    }

    fn point_strategy() -> impl Strategy<Value = f64> {
        prop_oneof![
            -10.0..10.0f64,
            prop::sample::select(vec![
                0.0,
                -0.0,
                1.0,
                -1.0,
                0.5,
                2.0,
                -2.5,
                1e300,
                -1e300,
                1e-310,
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                PI,
            ]),
            any::<f64>(),
        ]
    }

    use crate::proptest_config as config;

    proptest! {
        #![proptest_config(config(2000))]

        #[test]
        fn random_expressions_match_meval(
            src in expression_strategy(),
            points in prop::collection::vec((point_strategy(), point_strategy()), 1..6),
        ) {
            let ours = Expression::parse(&src).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let theirs = meval_fn(&src);
            let tied = meval_with_zero_ties(&src).expect("meval accepts what parse does");
            let xs: Vec<f64> = points.iter().map(|p| p.0).collect();
            let mut row = Vec::new();
            for &(x, z) in &points {
                let (a, b) = (ours.eval(x, z), theirs(x, z));
                // Bit for bit against meval with the same rule for zero ties.
                let t = tied(x, z);
                prop_assert!(same(a, t), "{} at ({}, {}): ours {:?}, meval tied {:?}", src, x, z, a, t);
                // A zero whose sign differs after min/max (meval's fold may return either)
                // carries on as the sign of what it divides or multiplies: -z/min(x,-x) at
                // x = 0 is +inf here and -inf in meval; through atan2 it becomes 0 against
                // -pi (atan2(x, pi*max(x, z)) at (-0, 0)). Such ties come from zero inputs
                // (or arguments that cancel to zero; the fixed seed holds none of those).
                let minmax = src.contains("min") || src.contains("max");
                let signed_zero_tie = minmax && (a.abs() == b.abs() || x == 0.0 || z == 0.0);
                prop_assert!(
                    same_but_zero_sign(a, b) || signed_zero_tie,
                    "{} at ({}, {}): ours {:?}, meval {:?}", src, x, z, a, b
                );
                ours.eval_row(&xs, z, &mut row);
                for (&xi, &r) in xs.iter().zip(&row) {
                    let (s, m) = (ours.eval(xi, z), theirs(xi, z));
                    prop_assert!(same(r, s), "{} row at ({}, {}): {:?} vs eval {:?}", src, xi, z, r, s);
                    let tie = minmax && (r.abs() == m.abs() || xi == 0.0 || z == 0.0);
                    prop_assert!(
                        same_but_zero_sign(r, m) || tie,
                        "{} row at ({}, {}): {:?} vs meval {:?}", src, xi, z, r, m
                    );
                }
            }
        }

        /// eval_row and eval agree bit for bit, zero signs included, on random expressions
        /// and on ones made to produce ties of 0 and −0 in max/min.
        #[test]
        fn eval_row_matches_eval_bit_for_bit(
            src in prop_oneof![expression_strategy(), zero_tie_strategy()],
            points in prop::collection::vec(
                (
                    prop_oneof![
                        3 => prop::sample::select(vec![
                            0.0, -0.0, 1.0, -1.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN,
                        ]),
                        1 => point_strategy(),
                    ],
                    prop::sample::select(vec![0.0, -0.0, 1.0, -1.0, f64::NEG_INFINITY, 2.5]),
                ),
                1..40,
            ),
        ) {
            let ours = Expression::parse(&src).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let xs: Vec<f64> = points.iter().map(|p| p.0).collect();
            let mut row = Vec::new();
            for &(_, z) in &points {
                ours.eval_row(&xs, z, &mut row);
                for (&x, &r) in xs.iter().zip(&row) {
                    let s = ours.eval(x, z);
                    prop_assert!(
                        r.to_bits() == s.to_bits() || (r.is_nan() && s.is_nan()),
                        "{} at ({:?}, {:?}): eval_row {:?}, eval {:?}", src, x, z, r, s
                    );
                }
            }
        }

        /// Junk made of expression pieces: never a panic, and accepted exactly when meval
        /// accepts it (with the same values).
        #[test]
        fn junk_is_accepted_exactly_when_meval_accepts_it(
            input in junk_strategy()
        ) {
            let result = Expression::parse(&input);
            if let Ok((_, src)) = strip_input(&input) {
                let theirs = meval::Expr::from_str(src).and_then(|e| e.bind2("x", "z"));
                prop_assert_eq!(result.is_ok(), theirs.is_ok(), "{:?}: {:?}", input, result);
                if let (Ok(ours), Ok(theirs)) = (result, theirs) {
                    for (x, z) in [(0.5, -1.5), (0.0, 0.0), (2.0, 3.0)] {
                        prop_assert!(same_but_zero_sign(ours.eval(x, z), theirs(x, z)));
                    }
                }
            } else {
                prop_assert!(result.is_err());
            }
        }

        #[test]
        fn arbitrary_text_never_panics(input in any::<String>()) {
            if let Err(Error::Expression { column, input: typed, .. }) = Expression::parse(&input) {
                prop_assert_eq!(&typed, &input);
                prop_assert!(column <= input.chars().count());
            }
        }
    }

    /// `cargo test --release --lib expr::tests::timing -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn timing() {
        use std::hint::black_box;
        use std::time::Instant;
        let src = "sin(x)*cos(z) + exp(-(x^2+z^2))";
        let e = parse(src);
        let xs: Vec<f64> = (0..1000).map(|i| i as f64 * 0.006 - 3.0).collect();
        let zs: Vec<f64> = (0..1000).map(|i| i as f64 * 0.006 - 3.0).collect();
        let samples = (xs.len() * zs.len()) as f64;

        let start = Instant::now();
        let mut sum = 0.0;
        for &z in &zs {
            for &x in &xs {
                sum += e.eval(black_box(x), black_box(z));
            }
        }
        let eval_ns = start.elapsed().as_nanos() as f64 / samples;

        let start = Instant::now();
        let mut out = Vec::new();
        let mut row_sum = 0.0;
        for &z in &zs {
            e.eval_row(black_box(&xs), black_box(z), &mut out);
            row_sum += out.iter().sum::<f64>();
        }
        let row_ns = start.elapsed().as_nanos() as f64 / samples;

        let m = meval_fn(src);
        let start = Instant::now();
        let mut meval_sum = 0.0;
        for &z in &zs {
            for &x in &xs {
                meval_sum += m(black_box(x), black_box(z));
            }
        }
        let meval_ns = start.elapsed().as_nanos() as f64 / samples;

        let start = Instant::now();
        let mut native_sum = 0.0;
        for &z in &zs {
            for &x in &xs {
                let (x, z) = (black_box(x), black_box(z));
                // A literal 2.0 would let LLVM turn powf into x*x, which is not what meval
                // computes (glibc's pow(x, 2) is not always x*x).
                let two = black_box(2.0);
                native_sum += x.sin() * z.cos() + (-(x.powf(two) + z.powf(two))).exp();
            }
        }
        let native_ns = start.elapsed().as_nanos() as f64 / samples;

        assert_eq!(sum.to_bits(), meval_sum.to_bits());
        assert_eq!(sum.to_bits(), native_sum.to_bits());
        assert!((sum - row_sum).abs() <= 1e-9 * sum.abs());
        eprintln!(
            "{src}: eval {eval_ns:.1} ns/sample, eval_row {row_ns:.1} ns/sample, \
             meval {meval_ns:.1} ns/sample, the same libm calls hand-written {native_ns:.1} ns/sample"
        );
    }
}
