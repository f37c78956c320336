"""A small, deterministic TFLite -> ONNX converter for float MediaPipe models.

It covers the operators used by MediaPipe's ``palm_detection_full.tflite`` and
``hand_landmark_full.tflite`` (0.10.14) and refuses anything else with a
:class:`ConversionError`:

    DEQUANTIZE (float16 constants), CONV_2D, DEPTHWISE_CONV_2D, ADD, PRELU,
    MAX_POOL_2D, PAD, RESIZE_BILINEAR, RESHAPE, CONCATENATION, MEAN,
    FULLY_CONNECTED, LOGISTIC

Layout: the ONNX graph keeps the TFLite NHWC input and output shapes; inside,
rank-4 activations are carried as NCHW (what ONNX Conv/MaxPool/Resize expect)
and Transposes are inserted lazily where an operator needs the NHWC view
(RESHAPE, graph outputs).

Constants: float16 weights that TFLite dequantizes at load time stay float16
initializers followed by a ``Cast`` to float32 (exact, like TFLite's
DEQUANTIZE; onnxruntime folds it at session creation). Weight layouts are
permuted at conversion time, which is exact.

Reproducibility: node, value and initializer names are derived from the TFLite
operator/tensor order only, doc strings are empty and the producer fields,
IR version and opset are fixed, so the same ``.tflite`` bytes always give the
same ``.onnx`` bytes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import onnx
import tflite
from onnx import TensorProto, helper, numpy_helper

OPSET = 17
IR_VERSION = 8
PRODUCER_NAME = "apfd-tflite-to-onnx"
PRODUCER_VERSION = "1"

NHWC_TO_NCHW = (0, 3, 1, 2)  # nchw[i] = nhwc[NHWC_TO_NCHW[i]]
NCHW_TO_NHWC = (0, 2, 3, 1)
OHWI_TO_OIHW = (0, 3, 1, 2)  # CONV_2D filters
DW_1HWC_TO_C1HW = (3, 0, 1, 2)  # DEPTHWISE_CONV_2D filters

NCHW = "nchw"
NATIVE = "native"  # the TFLite layout (NHWC for rank 4)

_BUILTIN_NAMES = {v: k for k, v in vars(tflite.BuiltinOperator).items() if not k.startswith("_")}
_TFLITE_DTYPES = {
    tflite.TensorType.FLOAT32: np.dtype("float32"),
    tflite.TensorType.FLOAT16: np.dtype("float16"),
    tflite.TensorType.INT32: np.dtype("int32"),
    tflite.TensorType.INT64: np.dtype("int64"),
    tflite.TensorType.UINT8: np.dtype("uint8"),
    tflite.TensorType.INT8: np.dtype("int8"),
}
_PADDING_SAME = tflite.Padding.SAME
_PADDING_VALID = tflite.Padding.VALID


class ConversionError(Exception):
    """The TFLite model uses something this converter does not support."""


@dataclass(frozen=True)
class _TensorInfo:
    index: int
    name: str
    shape: tuple[int, ...]
    dtype: np.dtype

    @property
    def rank(self) -> int:
        return len(self.shape)


def _options(op, cls):
    table = op.BuiltinOptions()
    if table is None:
        return None
    opts = cls()
    opts.Init(table.Bytes, table.Pos)
    return opts


def _same_or_valid_pads(in_hw, kernel_hw, stride_hw, dilation_hw, padding) -> list[int]:
    """TensorFlow SAME/VALID padding as explicit ONNX pads [top, left, bottom, right]."""
    if padding == _PADDING_VALID:
        return [0, 0, 0, 0]
    if padding != _PADDING_SAME:
        raise ConversionError(f"unsupported padding type {padding}")
    begin, end = [], []
    for size, k, s, d in zip(in_hw, kernel_hw, stride_hw, dilation_hw):
        out = -(-size // s)
        effective = (k - 1) * d + 1
        total = max((out - 1) * s + effective - size, 0)
        begin.append(total // 2)
        end.append(total - total // 2)
    return begin + end


class _Converter:
    def __init__(self, model_bytes: bytes, input_names: Mapping[str, str],
                 output_names: Mapping[str, str], graph_name: str):
        self.model = tflite.Model.GetRootAsModel(model_bytes, 0)
        if self.model.SubgraphsLength() != 1:
            raise ConversionError(f"expected 1 subgraph, found {self.model.SubgraphsLength()}")
        self.graph = self.model.Subgraphs(0)
        self.graph_name = graph_name
        self.opcodes = []
        for i in range(self.model.OperatorCodesLength()):
            oc = self.model.OperatorCodes(i)
            if oc.CustomCode():
                raise ConversionError(f"custom operator {oc.CustomCode()!r} is not supported")
            self.opcodes.append(max(oc.BuiltinCode(), oc.DeprecatedBuiltinCode()))
        self.tensors = [self._tensor_info(i) for i in range(self.graph.TensorsLength())]

        self.consts: dict[int, np.ndarray] = {}
        for t in range(len(self.tensors)):
            data = self._buffer(t)
            if data is not None:
                self.consts[t] = data

        self.values: dict[int, tuple[str, str]] = {}  # tflite tensor -> (onnx value name, layout)
        self.nodes: list[onnx.NodeProto] = []
        self.initializers: list[onnx.TensorProto] = []
        self._const_names: dict[tuple, str] = {}
        self._transposed: dict[tuple[int, str], str] = {}

        self.inputs = self._map_io(self.graph.InputsLength(), self.graph.Inputs, input_names, "input")
        self.outputs = self._map_io(self.graph.OutputsLength(), self.graph.Outputs, output_names, "output")
        self.output_name_of = {t: name for t, name in self.outputs}

    # ------------------------------------------------------------------ reading
    def _tensor_info(self, i: int) -> _TensorInfo:
        t = self.graph.Tensors(i)
        dtype = _TFLITE_DTYPES.get(t.Type())
        if dtype is None:
            raise ConversionError(f"tensor {i} has unsupported type {t.Type()}")
        q = t.Quantization()
        if q is not None and q.ScaleLength():
            raise ConversionError(f"tensor {i} ({t.Name().decode()}) is quantized; not supported")
        shape = tuple(int(s) for s in t.ShapeAsNumpy()) if t.ShapeLength() else ()
        return _TensorInfo(i, t.Name().decode(), shape, dtype)

    def _buffer(self, i: int) -> np.ndarray | None:
        info = self.tensors[i]
        buf = self.model.Buffers(self.graph.Tensors(i).Buffer())
        if buf is None or buf.DataLength() == 0:
            if buf is not None and buf.Offset() > 1:
                raise ConversionError("external (offset) buffers are not supported")
            return None
        raw = buf.DataAsNumpy().tobytes()
        return np.frombuffer(raw, dtype=info.dtype.newbyteorder("<")).astype(info.dtype).reshape(info.shape)

    def _map_io(self, count, getter, names: Mapping[str, str], what: str) -> list[tuple[int, str]]:
        found = {self.tensors[getter(i)].name: getter(i) for i in range(count)}
        if set(found) != set(names):
            raise ConversionError(f"model {what}s are {sorted(found)}, expected {sorted(names)}")
        return [(found[src], dst) for src, dst in names.items()]

    # ------------------------------------------------------------------ emitting
    def _node(self, op_type: str, inputs: list[str], outputs: list[str], name: str, **attrs) -> None:
        self.nodes.append(helper.make_node(op_type, inputs, outputs, name=name, **attrs))

    def _const(self, key: tuple, value: np.ndarray) -> str:
        """An initializer (float16 ones get a Cast to float32); deduplicated by key."""
        if key in self._const_names:
            return self._const_names[key]
        name = f"c{len(self._const_names)}"
        value = np.ascontiguousarray(value)
        if value.dtype == np.float16:
            self.initializers.append(numpy_helper.from_array(value, name + "_f16"))
            self._node("Cast", [name + "_f16"], [name], name=f"cast_{name}", to=TensorProto.FLOAT)
        else:
            self.initializers.append(numpy_helper.from_array(value, name))
        self._const_names[key] = name
        return name

    def _int64(self, values) -> str:
        arr = np.asarray(values, dtype=np.int64)
        return self._const(("i64", arr.shape, tuple(arr.ravel().tolist())), arr)

    def _float(self, value: float) -> str:
        return self._const(("f32", float(value)), np.asarray(value, dtype=np.float32))

    def _weight(self, t: int, perm: tuple[int, ...] | None = None) -> str:
        if t not in self.consts:
            raise ConversionError(f"tensor {t} ({self.tensors[t].name}) must be constant")
        value = self.consts[t]
        if perm is not None:
            value = value.transpose(perm)
        return self._const(("w", t, perm), value)

    def _broadcast_const(self, t: int, layout: str, out_rank: int) -> str:
        """A constant operand of an elementwise op whose other operand has ``layout``."""
        value = self.consts[t]
        if layout == NCHW and out_rank == 4:
            if value.ndim > 4:
                raise ConversionError(f"constant {t} has rank {value.ndim}")
            value = value.reshape((1,) * (4 - value.ndim) + value.shape).transpose(NHWC_TO_NCHW)
            return self._const(("bc", t, NCHW), value)
        return self._const(("bc", t, NATIVE), value)

    def _get(self, t: int, layout: str) -> str:
        """The ONNX value holding tflite tensor ``t`` in ``layout``."""
        if t in self.consts:
            raise ConversionError(f"tensor {t} ({self.tensors[t].name}) is constant, expected a runtime value")
        if t not in self.values:
            raise ConversionError(f"tensor {t} ({self.tensors[t].name}) is used before it is produced")
        name, have = self.values[t]
        if self.tensors[t].rank != 4 or have == layout:
            return name
        key = (t, layout)
        if key not in self._transposed:
            perm = NHWC_TO_NCHW if layout == NCHW else NCHW_TO_NHWC
            out = f"t{t}_{layout}"
            self._node("Transpose", [name], [out], name=f"transpose_t{t}_{layout}", perm=list(perm))
            self._transposed[key] = out
        return self._transposed[key]

    def _define(self, t: int, layout: str) -> str:
        """Name for the output tensor ``t`` of the op being converted."""
        if t in self.values or t in self.consts:
            raise ConversionError(f"tensor {t} is produced twice")
        if self.tensors[t].rank != 4:
            layout = NATIVE
        if t in self.output_name_of and layout == NATIVE:
            name = self.output_name_of[t]
        else:
            name = f"t{t}"
        self.values[t] = (name, layout)
        return name

    def _activate(self, k: int, raw: str, out: str, fused: int) -> None:
        """Write ``raw`` through the TFLite fused activation into ``out``."""
        A = tflite.ActivationFunctionType
        if fused == A.NONE:
            self._node("Identity", [raw], [out], name=f"op{k}_identity")
        elif fused == A.RELU:
            self._node("Relu", [raw], [out], name=f"op{k}_relu")
        elif fused == A.RELU6:
            self._node("Clip", [raw, self._float(0.0), self._float(6.0)], [out], name=f"op{k}_relu6")
        elif fused == A.RELU_N1_TO_1:
            self._node("Clip", [raw, self._float(-1.0), self._float(1.0)], [out], name=f"op{k}_relu_n1_to_1")
        elif fused == A.TANH:
            self._node("Tanh", [raw], [out], name=f"op{k}_tanh")
        else:
            raise ConversionError(f"operator {k}: unsupported fused activation {fused}")

    def _result(self, k: int, op_type: str, inputs: list[str], out_t: int, layout: str,
                fused: int = 0, **attrs) -> None:
        """Emit the main node of operator ``k`` (plus its fused activation, if any)."""
        out = self._define(out_t, layout)
        if fused == tflite.ActivationFunctionType.NONE:
            self._node(op_type, inputs, [out], name=f"op{k}_{op_type.lower()}", **attrs)
        else:
            raw = f"op{k}_raw"
            self._node(op_type, inputs, [raw], name=f"op{k}_{op_type.lower()}", **attrs)
            self._activate(k, raw, out, fused)

    # ------------------------------------------------------------------ operators
    def op_dequantize(self, k, op, ins, outs):
        (src,), (dst,) = ins, outs
        if src not in self.consts or self.consts[src].dtype != np.float16:
            raise ConversionError(f"operator {k}: only DEQUANTIZE of float16 constants is supported")
        # Keep the float16 payload: the Cast emitted at first use is exactly this dequantization.
        self.consts[dst] = self.consts[src]

    def op_conv_2d(self, k, op, ins, outs):
        o = _options(op, tflite.Conv2DOptions)
        x, w, b = ins[0], ins[1], ins[2] if len(ins) > 2 else -1
        kh, kw = self.tensors[w].shape[1:3]
        in_hw = self.tensors[x].shape[1:3]
        pads = _same_or_valid_pads(in_hw, (kh, kw), (o.StrideH(), o.StrideW()),
                                   (o.DilationHFactor(), o.DilationWFactor()), o.Padding())
        inputs = [self._get(x, NCHW), self._weight(w, OHWI_TO_OIHW)]
        if b >= 0:
            inputs.append(self._weight(b))
        self._result(k, "Conv", inputs, outs[0], NCHW, o.FusedActivationFunction(),
                     kernel_shape=[kh, kw], strides=[o.StrideH(), o.StrideW()],
                     dilations=[o.DilationHFactor(), o.DilationWFactor()], pads=pads, group=1)

    def op_depthwise_conv_2d(self, k, op, ins, outs):
        o = _options(op, tflite.DepthwiseConv2DOptions)
        x, w, b = ins[0], ins[1], ins[2] if len(ins) > 2 else -1
        _, kh, kw, out_c = self.tensors[w].shape
        in_c = self.tensors[x].shape[3]
        if out_c != in_c * o.DepthMultiplier() and o.DepthMultiplier() != 0:
            raise ConversionError(f"operator {k}: depth multiplier does not match the filter")
        pads = _same_or_valid_pads(self.tensors[x].shape[1:3], (kh, kw), (o.StrideH(), o.StrideW()),
                                   (o.DilationHFactor(), o.DilationWFactor()), o.Padding())
        inputs = [self._get(x, NCHW), self._weight(w, DW_1HWC_TO_C1HW)]
        if b >= 0:
            inputs.append(self._weight(b))
        self._result(k, "Conv", inputs, outs[0], NCHW, o.FusedActivationFunction(),
                     kernel_shape=[kh, kw], strides=[o.StrideH(), o.StrideW()],
                     dilations=[o.DilationHFactor(), o.DilationWFactor()], pads=pads, group=in_c)

    def op_max_pool_2d(self, k, op, ins, outs):
        o = _options(op, tflite.Pool2DOptions)
        x = ins[0]
        kernel = (o.FilterHeight(), o.FilterWidth())
        strides = (o.StrideH(), o.StrideW())
        pads = _same_or_valid_pads(self.tensors[x].shape[1:3], kernel, strides, (1, 1), o.Padding())
        self._result(k, "MaxPool", [self._get(x, NCHW)], outs[0], NCHW, o.FusedActivationFunction(),
                     kernel_shape=list(kernel), strides=list(strides), pads=pads)

    def op_add(self, k, op, ins, outs):
        o = _options(op, tflite.AddOptions)
        out_rank = self.tensors[outs[0]].rank
        runtime = [t for t in ins if t not in self.consts]
        if not runtime:
            raise ConversionError(f"operator {k}: ADD of two constants")
        layout = NCHW if out_rank == 4 and all(self.tensors[t].rank == 4 for t in runtime) else NATIVE
        if layout == NATIVE and out_rank == 4:
            raise ConversionError(f"operator {k}: ADD broadcasting a lower-rank runtime tensor")
        inputs = [self._broadcast_const(t, layout, out_rank) if t in self.consts else self._get(t, layout)
                  for t in ins]
        self._result(k, "Add", inputs, outs[0], layout, o.FusedActivationFunction() if o else 0)

    def op_prelu(self, k, op, ins, outs):
        """PRELU; a per-channel one on NCHW data is lowered to alpha*x + (1-alpha)*relu(x).

        onnxruntime's NCHWc layout optimiser has no PRelu kernel, so a native PRelu
        forces a reorder out of and back into the blocked layout around each of the
        palm model's 31 PRELUs (about half its CPU time).  The two 1x1 depthwise
        Convs, the Relu and the Add all stay blocked.  The result differs from PRelu
        only by float32 rounding (x > 0: alpha*x + (1-alpha)*x; x <= 0: alpha*x).
        """
        x, alpha = ins
        if alpha not in self.consts:
            raise ConversionError(f"operator {k}: PRELU alpha must be constant")
        rank = self.tensors[x].rank
        layout = NCHW if rank == 4 else NATIVE
        a = self.consts[alpha].astype(np.float32)
        channels = self.tensors[x].shape[-1]
        per_channel = rank == 4 and a.size == channels and a.shape[-1] == channels
        if not per_channel:
            self._result(k, "PRelu", [self._get(x, layout), self._broadcast_const(alpha, layout, rank)],
                         outs[0], layout)
            return
        xin = self._get(x, NCHW)
        w_alpha = self._const(("prelu_alpha", alpha), a.reshape(channels, 1, 1, 1))
        w_rest = self._const(("prelu_rest", alpha), (np.float32(1.0) - a).reshape(channels, 1, 1, 1))
        conv = dict(kernel_shape=[1, 1], strides=[1, 1], pads=[0, 0, 0, 0], dilations=[1, 1], group=channels)
        self._node("Relu", [xin], [f"op{k}_relu"], name=f"op{k}_relu")
        self._node("Conv", [xin, w_alpha], [f"op{k}_alpha_x"], name=f"op{k}_alpha_x", **conv)
        self._node("Conv", [f"op{k}_relu", w_rest], [f"op{k}_rest_relu"], name=f"op{k}_rest_relu", **conv)
        self._node("Add", [f"op{k}_alpha_x", f"op{k}_rest_relu"], [self._define(outs[0], NCHW)], name=f"op{k}_add")

    def op_logistic(self, k, op, ins, outs):
        (x,) = ins
        layout = self.values[x][1] if x in self.values else NATIVE
        self._result(k, "Sigmoid", [self._get(x, layout)], outs[0], layout)

    def op_pad(self, k, op, ins, outs):
        x, paddings = ins[0], ins[1]
        if paddings not in self.consts:
            raise ConversionError(f"operator {k}: PAD paddings must be constant")
        pads = self.consts[paddings].astype(np.int64)
        layout = NCHW if self.tensors[x].rank == 4 else NATIVE
        if layout == NCHW:
            pads = pads[list(NHWC_TO_NCHW)]
        onnx_pads = self._int64(np.concatenate([pads[:, 0], pads[:, 1]]))
        self._result(k, "Pad", [self._get(x, layout), onnx_pads, self._float(0.0)], outs[0], layout,
                     mode="constant")

    def op_resize_bilinear(self, k, op, ins, outs):
        o = _options(op, tflite.ResizeBilinearOptions)
        x, size = ins
        if size not in self.consts:
            raise ConversionError(f"operator {k}: RESIZE_BILINEAR size must be constant")
        n, _, _, c = self.tensors[x].shape
        h, w = (int(v) for v in self.consts[size])
        if o.AlignCorners():
            mode = "align_corners"
        elif o.HalfPixelCenters():
            mode = "half_pixel"
        else:
            mode = "asymmetric"
        self._result(k, "Resize", [self._get(x, NCHW), "", "", self._int64([n, c, h, w])], outs[0], NCHW,
                     mode="linear", coordinate_transformation_mode=mode)

    def op_reshape(self, k, op, ins, outs):
        x = ins[0]
        if len(ins) > 1 and ins[1] >= 0 and ins[1] in self.consts:
            shape = [int(v) for v in self.consts[ins[1]].ravel()]
        else:
            o = _options(op, tflite.ReshapeOptions)
            if o is None or o.NewShapeLength() == 0:
                raise ConversionError(f"operator {k}: RESHAPE needs a constant shape")
            shape = [int(v) for v in o.NewShapeAsNumpy()]
        self._result(k, "Reshape", [self._get(x, NATIVE), self._int64(shape)], outs[0], NATIVE)

    def op_concatenation(self, k, op, ins, outs):
        o = _options(op, tflite.ConcatenationOptions)
        rank = self.tensors[outs[0]].rank
        axis = o.Axis() % rank
        layout = NCHW if rank == 4 else NATIVE
        if layout == NCHW:
            axis = NHWC_TO_NCHW.index(axis)
        inputs = [self._broadcast_const(t, layout, rank) if t in self.consts else self._get(t, layout) for t in ins]
        self._result(k, "Concat", inputs, outs[0], layout, o.FusedActivationFunction(), axis=axis)

    def op_mean(self, k, op, ins, outs):
        o = _options(op, tflite.ReducerOptions)
        x, axes_t = ins
        if axes_t not in self.consts:
            raise ConversionError(f"operator {k}: MEAN axes must be constant")
        rank = self.tensors[x].rank
        axes = sorted({int(a) % rank for a in self.consts[axes_t].ravel()})
        keep = bool(o.KeepDims()) if o else False
        if rank != 4:
            self._result(k, "ReduceMean", [self._get(x, NATIVE)], outs[0], NATIVE, axes=axes, keepdims=int(keep))
            return
        onnx_axes = sorted(NHWC_TO_NCHW.index(a) for a in axes)
        if keep:
            self._result(k, "ReduceMean", [self._get(x, NCHW)], outs[0], NCHW, axes=onnx_axes, keepdims=1)
            return
        kept_nchw = [d for d in NHWC_TO_NCHW if d not in axes]  # NHWC dims left, in NCHW order
        kept_native = sorted(kept_nchw)
        if kept_nchw == kept_native:
            self._result(k, "ReduceMean", [self._get(x, NCHW)], outs[0], NATIVE, axes=onnx_axes, keepdims=0)
            return
        raw = f"op{k}_reduced"
        self._node("ReduceMean", [self._get(x, NCHW)], [raw], name=f"op{k}_reducemean", axes=onnx_axes, keepdims=0)
        perm = [kept_nchw.index(d) for d in kept_native]
        self._node("Transpose", [raw], [self._define(outs[0], NATIVE)], name=f"op{k}_transpose", perm=perm)

    def op_fully_connected(self, k, op, ins, outs):
        o = _options(op, tflite.FullyConnectedOptions)
        x, w, b = ins[0], ins[1], ins[2] if len(ins) > 2 else -1
        if o is not None and o.KeepNumDims() and self.tensors[x].rank != 2:
            raise ConversionError(f"operator {k}: FULLY_CONNECTED keep_num_dims is not supported")
        if o is not None and o.WeightsFormat() != tflite.FullyConnectedOptionsWeightsFormat.DEFAULT:
            raise ConversionError(f"operator {k}: shuffled FULLY_CONNECTED weights are not supported")
        a = self._get(x, NATIVE)
        in_features = self.tensors[w].shape[1]
        if self.tensors[x].rank != 2:
            flat = f"op{k}_flat"
            self._node("Reshape", [a, self._int64([-1, in_features])], [flat], name=f"op{k}_flatten")
            a = flat
        inputs = [a, self._weight(w)]
        if b >= 0:
            inputs.append(self._weight(b))
        self._result(k, "Gemm", inputs, outs[0], NATIVE, o.FusedActivationFunction() if o else 0, transB=1)

    # ------------------------------------------------------------------ driver
    def convert(self, metadata: Mapping[str, str]) -> onnx.ModelProto:
        graph_inputs = []
        for t, name in self.inputs:
            info = self.tensors[t]
            if info.dtype != np.float32:
                raise ConversionError(f"input {info.name} is {info.dtype}, expected float32")
            self.values[t] = (name, NATIVE)
            graph_inputs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, list(info.shape)))

        for k in range(self.graph.OperatorsLength()):
            op = self.graph.Operators(k)
            code = self.opcodes[op.OpcodeIndex()]
            opname = _BUILTIN_NAMES.get(code, str(code))
            handler = getattr(self, f"op_{opname.lower()}", None)
            if handler is None:
                raise ConversionError(f"operator {k}: {opname} is not supported")
            ins = [int(op.Inputs(i)) for i in range(op.InputsLength())]
            outs = [int(op.Outputs(i)) for i in range(op.OutputsLength())]
            handler(k, op, ins, outs)

        graph_outputs = []
        for t, name in self.outputs:
            info = self.tensors[t]
            value = self._get(t, NATIVE)
            if value != name:
                self._node("Identity", [value], [name], name=f"output_{name}")
            graph_outputs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, list(info.shape)))

        graph = helper.make_graph(self.nodes, self.graph_name, graph_inputs, graph_outputs,
                                  initializer=self.initializers)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                                  producer_name=PRODUCER_NAME, producer_version=PRODUCER_VERSION,
                                  ir_version=IR_VERSION)
        model.doc_string = ""
        model.domain = ""
        model.model_version = 0
        for key in sorted(metadata):
            entry = model.metadata_props.add()
            entry.key, entry.value = key, str(metadata[key])
        onnx.checker.check_model(model, full_check=True)
        return model


def convert(model_bytes: bytes, *, input_names: Mapping[str, str], output_names: Mapping[str, str],
            graph_name: str, metadata: Mapping[str, str] | None = None) -> bytes:
    """Convert TFLite flatbuffer bytes to serialized ONNX bytes.

    ``input_names``/``output_names`` map TFLite tensor names to ONNX value names;
    the ONNX outputs follow the order of ``output_names``.
    """
    proto = _Converter(model_bytes, input_names, output_names, graph_name).convert(metadata or {})
    return proto.SerializeToString()


def operator_counts(model_bytes: bytes) -> dict[str, int]:
    """How many of each builtin operator the TFLite model uses (for reports/tests)."""
    model = tflite.Model.GetRootAsModel(model_bytes, 0)
    codes = [max(model.OperatorCodes(i).BuiltinCode(), model.OperatorCodes(i).DeprecatedBuiltinCode())
             for i in range(model.OperatorCodesLength())]
    counts: dict[str, int] = {}
    for g in range(model.SubgraphsLength()):
        sub = model.Subgraphs(g)
        for k in range(sub.OperatorsLength()):
            name = _BUILTIN_NAMES.get(codes[sub.Operators(k).OpcodeIndex()], "?")
            counts[name] = counts.get(name, 0) + 1
    return dict(sorted(counts.items()))
