// The report's script: the figures check, and every figure with curves
// redrawn as an interactive chart from the JSON beside its picture.
//
// A chart is one or more panels stacked, sharing the x range. Wheel over a
// panel zooms x about the cursor (shift + wheel zooms y); dragging pans;
// double-click or "Reset" restores the full range; a legend entry toggles
// its trace; hovering shows x and every visible trace's value at the
// sample nearest the cursor, to five significant figures. While y has not
// been zoomed or panned it fits the visible data. The picture stays in
// the page (hidden), for printing and for the figures check.
(function () {
  'use strict';
  var NS = 'http://www.w3.org/2000/svg';
  var PALETTE = ['#0072B2', '#D55E00', '#009E73', '#CC79A7', '#56B4E9', '#E69F00', '#000000', '#F0E442'];
  var M = { left: 78, right: 28, top: 34, bottom: 52 };

  function el(tag, attrs, parent) {
    var e = document.createElementNS(NS, tag);
    for (var k in attrs) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }

  function html(tag, cls, parent, text) {
    var e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    if (parent) parent.appendChild(e);
    return e;
  }

  // Tick labels as the static figures write them: zero within 1e-9 of
  // the span, plain between 1e-3 and 1e4, else scientific.
  function tick(v, span) {
    var a = Math.abs(v);
    if (a === 0 || a <= 1e-9 * Math.abs(span)) return '0';
    if (a >= 1e-3 && a < 1e4) return String(parseFloat(v.toFixed(3)));
    return v.toExponential(1);
  }

  function five(v) {
    var a = Math.abs(v);
    if (a !== 0 && (a < 1e-4 || a >= 1e6)) return v.toExponential(4);
    return String(parseFloat(v.toPrecision(5)));
  }

  function linearTicks(lo, hi) {
    var raw = (hi - lo) / 6, p = Math.pow(10, Math.floor(Math.log10(raw)));
    var step = [1, 2, 5, 10].map(function (m) { return m * p; }).find(function (s) { return s >= raw; });
    var out = [], first = Math.ceil(lo / step) * step;
    // By index, not by adding steps: far out on an axis a step can be
    // below the values' resolution, and adding it would never get past hi.
    for (var i = 0; i < 20 && isFinite(first); i++) {
      var v = first + i * step;
      if (v > hi + 1e-9 * step) break;
      out.push(v);
    }
    return out;
  }

  // Ticks on a log axis, given log10 of its ends.
  function logTicks(lo, hi) {
    var out = [], decades = hi - lo, mults = decades > 4 ? [1] : decades > 1.5 ? [1, 2, 5] : [1, 2, 3, 5, 7];
    for (var d = Math.floor(lo); d <= Math.ceil(hi); d++) {
      mults.forEach(function (m) {
        var v = Math.log10(m) + d;
        if (v >= lo - 1e-12 && v <= hi + 1e-12) out.push(v);
      });
    }
    if (out.length < 2) return linearTicks(Math.pow(10, lo), Math.pow(10, hi)).map(Math.log10).filter(isFinite);
    return out;
  }

  function Panel(chart, spec, xs, index) {
    this.chart = chart;
    this.spec = spec;
    this.log = spec.x_log;
    var self = this;
    this.series = spec.series.map(function (s, k) {
      var x = xs[s.x];
      var ax = self.log ? x.map(Math.log10) : x.slice();
      var sorted = true;
      for (var i = 1; i < ax.length; i++) if (ax[i] < ax[i - 1]) { sorted = false; break; }
      return { label: s.label, markers: s.markers, x: x, ax: ax, y: s.y, sorted: sorted,
               colour: PALETTE[k % PALETTE.length], visible: true };
    });
    var box = html('div', 'panel', chart.root);
    var keys = html('div', 'keys', box);
    this.series.forEach(function (s) {
      var b = html('button', 'key', keys);
      b.type = 'button';
      b.setAttribute('aria-pressed', 'true');
      var sw = html('span', 'swatch', b);
      sw.style.background = s.colour;
      b.appendChild(document.createTextNode(s.label));
      b.addEventListener('click', function () {
        s.visible = !s.visible;
        b.setAttribute('aria-pressed', String(s.visible));
        chart.draw();
      });
    });
    this.readout = html('div', 'readout', box, '\u00a0');
    var W = chart.width, PANEL_H = chart.height;
    this.svg = el('svg', { viewBox: '0 0 ' + W + ' ' + PANEL_H, role: 'img',
                           'aria-label': spec.title, 'data-panel': String(index) }, box);
    this.plot = { left: M.left, top: M.top, width: W - M.left - M.right, height: PANEL_H - M.top - M.bottom };
    this.svg.setAttribute('data-plot', [this.plot.left, this.plot.top, this.plot.width, this.plot.height].join(' '));
    this.svg.setAttribute('data-x-log', String(this.log));
    var clip = 'clip-' + chart.id + '-' + index;
    var defs = el('defs', {}, this.svg);
    el('rect', { x: this.plot.left, y: this.plot.top, width: this.plot.width, height: this.plot.height },
       el('clipPath', { id: clip }, defs));
    this.grid = el('g', {}, this.svg);
    this.traces = el('g', { 'clip-path': 'url(#' + clip + ')' }, this.svg);
    el('rect', { x: this.plot.left, y: this.plot.top, width: this.plot.width, height: this.plot.height,
                 fill: 'none', stroke: '#000' }, this.svg);
    this.cursor = el('line', { stroke: '#888', 'stroke-dasharray': '4 3', visibility: 'hidden' }, this.svg);
    el('text', { x: W / 2, y: 20, 'text-anchor': 'middle', style: 'font-size:16px' }, this.svg).textContent = spec.title;
    el('text', { x: this.plot.left + this.plot.width / 2, y: PANEL_H - 8, 'text-anchor': 'middle' }, this.svg).textContent = spec.x_label;
    el('text', { transform: 'translate(16 ' + (this.plot.top + this.plot.height / 2) + ') rotate(-90)',
                 'text-anchor': 'middle' }, this.svg).textContent = spec.y_label;
    this.yAuto = true;
    this.full = this.extent(null);
    this.y = this.full.y.slice();
    this.listen();
  }

  // The data's extent: x over everything, y over the visible traces
  // within `xRange` (all of x when null), padded by 5 %.
  Panel.prototype.extent = function (xRange) {
    var x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    this.series.forEach(function (s) {
      for (var i = 0; i < s.ax.length; i++) {
        x0 = Math.min(x0, s.ax[i]); x1 = Math.max(x1, s.ax[i]);
        if (!s.visible || (xRange && (s.ax[i] < xRange[0] || s.ax[i] > xRange[1]))) continue;
        y0 = Math.min(y0, s.y[i]); y1 = Math.max(y1, s.y[i]);
      }
    });
    if (!(y1 >= y0)) { y0 = this.y ? this.y[0] : 0; y1 = this.y ? this.y[1] : 1; }
    var pad = 0.05 * Math.max(y1 - y0, 1e-300 + Math.abs(y1) * 1e-6);
    if (x1 === x0) { x0 -= 0.5; x1 += 0.5; }
    return { x: [x0, x1], y: [y0 - pad, y1 + pad] };
  };

  Panel.prototype.px = function (ax) {
    var r = this.chart.x;
    return this.plot.left + (ax - r[0]) / (r[1] - r[0]) * this.plot.width;
  };
  Panel.prototype.py = function (y) {
    return this.plot.top + (this.y[1] - y) / (this.y[1] - this.y[0]) * this.plot.height;
  };

  Panel.prototype.draw = function () {
    var self = this, r = this.chart.x;
    if (this.yAuto) this.y = this.extent(r).y;
    while (this.grid.firstChild) this.grid.removeChild(this.grid.firstChild);
    while (this.traces.firstChild) this.traces.removeChild(this.traces.firstChild);
    var xt = this.log ? logTicks(r[0], r[1]) : linearTicks(r[0], r[1]);
    var yt = linearTicks(this.y[0], this.y[1]);
    var span = this.log ? 0 : r[1] - r[0];
    xt.forEach(function (t) {
      var x = self.px(t);
      el('line', { x1: x, x2: x, y1: self.plot.top, y2: self.plot.top + self.plot.height, stroke: '#e4e4e4' }, self.grid);
      el('text', { x: x, y: self.plot.top + self.plot.height + 18, 'text-anchor': 'middle' }, self.grid)
        .textContent = tick(self.log ? Math.pow(10, t) : t, span);
    });
    yt.forEach(function (t) {
      var y = self.py(t);
      el('line', { x1: self.plot.left, x2: self.plot.left + self.plot.width, y1: y, y2: y, stroke: '#e4e4e4' }, self.grid);
      el('text', { x: self.plot.left - 6, y: y + 5, 'text-anchor': 'end' }, self.grid)
        .textContent = tick(t, self.y[1] - self.y[0]);
    });
    this.series.forEach(function (s) {
      if (!s.visible) return;
      if (s.markers) {
        for (var i = 0; i < s.ax.length; i++) {
          if (s.ax[i] < r[0] || s.ax[i] > r[1]) continue;
          el('circle', { cx: self.px(s.ax[i]).toFixed(1), cy: self.py(s.y[i]).toFixed(1), r: 4, fill: s.colour }, self.traces);
        }
        return;
      }
      var d = [], lo = 0, hi = s.ax.length - 1;
      if (s.sorted) {
        lo = Math.max(0, lowerBound(s.ax, r[0]) - 1);
        hi = Math.min(s.ax.length - 1, lowerBound(s.ax, r[1]));
      }
      for (var k = lo; k <= hi; k++) {
        d.push((k === lo ? 'M' : 'L') + self.px(s.ax[k]).toFixed(1) + ' ' + self.py(s.y[k]).toFixed(1));
      }
      el('path', { d: d.join(''), fill: 'none', stroke: s.colour, 'stroke-width': 2,
                   'stroke-linejoin': 'round' }, self.traces);
    });
    // The ranges in data units, in full, for scripts (and tests) to read.
    this.svg.setAttribute('data-x-range', (this.log ? [Math.pow(10, r[0]), Math.pow(10, r[1])] : r).join(' '));
    this.svg.setAttribute('data-y-range', this.y.join(' '));
  };

  function lowerBound(a, v) {
    var lo = 0, hi = a.length;
    while (lo < hi) { var mid = (lo + hi) >> 1; if (a[mid] < v) lo = mid + 1; else hi = mid; }
    return lo;
  }

  // The panel's coordinates of a pointer event, in viewBox units.
  Panel.prototype.local = function (e) {
    var b = this.svg.getBoundingClientRect();
    var c = this.chart;
    return { x: (e.clientX - b.left) * c.width / b.width, y: (e.clientY - b.top) * c.height / b.height };
  };
  Panel.prototype.ax = function (px) {
    var r = this.chart.x;
    return r[0] + (px - this.plot.left) / this.plot.width * (r[1] - r[0]);
  };
  Panel.prototype.yAt = function (py) {
    return this.y[1] - (py - this.plot.top) / this.plot.height * (this.y[1] - this.y[0]);
  };

  Panel.prototype.hover = function (p) {
    var self = this, inside = p && p.x >= this.plot.left && p.x <= this.plot.left + this.plot.width;
    if (!inside) {
      this.cursor.setAttribute('visibility', 'hidden');
      this.readout.textContent = '\u00a0';
      return;
    }
    var a = this.ax(p.x);
    this.cursor.setAttribute('x1', p.x); this.cursor.setAttribute('x2', p.x);
    this.cursor.setAttribute('y1', this.plot.top); this.cursor.setAttribute('y2', this.plot.top + this.plot.height);
    this.cursor.setAttribute('visibility', 'visible');
    var parts = [];
    this.series.forEach(function (s) {
      if (!s.visible || !s.ax.length) return;
      var i = nearest(s, a);
      parts.push(s.label + ': ' + five(s.y[i]) + ' at ' + five(s.x[i]));
    });
    this.readout.textContent = this.spec.x_label + ' ' + five(this.log ? Math.pow(10, a) : a) + ' · ' + parts.join(' · ');
  };

  function nearest(s, a) {
    if (s.sorted) {
      var k = lowerBound(s.ax, a);
      if (k >= s.ax.length) return s.ax.length - 1;
      if (k > 0 && a - s.ax[k - 1] < s.ax[k] - a) return k - 1;
      return k;
    }
    var best = 0;
    for (var i = 1; i < s.ax.length; i++) if (Math.abs(s.ax[i] - a) < Math.abs(s.ax[best] - a)) best = i;
    return best;
  }

  Panel.prototype.listen = function () {
    var self = this, chart = this.chart, drag = null;
    this.svg.addEventListener('wheel', function (e) {
      e.preventDefault();
      var p = self.local(e), f = e.deltaY > 0 ? 1.25 : 0.8;
      if (e.shiftKey) {
        var y = self.yAt(p.y);
        self.yAuto = false;
        self.y = [y + (self.y[0] - y) * f, y + (self.y[1] - y) * f];
      } else {
        var a = self.ax(p.x), r = chart.x;
        // No closer than a millionth of the value: the curves hold six figures.
        if (f > 1 || (r[1] - r[0]) * f > 1e-6 * Math.max(Math.abs(a), 1e-300)) {
          chart.x = [a + (r[0] - a) * f, a + (r[1] - a) * f];
        }
      }
      chart.draw();
      self.hover(p);
    }, { passive: false });
    this.svg.addEventListener('pointerdown', function (e) {
      drag = { p: self.local(e), x: chart.x.slice(), y: self.y.slice() };
      if (self.svg.setPointerCapture && e.pointerId !== undefined) {
        try { self.svg.setPointerCapture(e.pointerId); } catch (err) { /* synthetic */ }
      }
    });
    this.svg.addEventListener('pointermove', function (e) {
      var p = self.local(e);
      if (drag && e.buttons) {
        var dx = (p.x - drag.p.x) / self.plot.width * (drag.x[1] - drag.x[0]);
        chart.x = [drag.x[0] - dx, drag.x[1] - dx];
        var dy = (p.y - drag.p.y) / self.plot.height * (drag.y[1] - drag.y[0]);
        if (Math.abs(p.y - drag.p.y) > 3) {
          self.yAuto = false;
          self.y = [drag.y[0] + dy, drag.y[1] + dy];
        }
        chart.draw();
      }
      self.hover(p);
    });
    this.svg.addEventListener('pointerup', function () { drag = null; });
    this.svg.addEventListener('pointerleave', function () { self.hover(null); });
    this.svg.addEventListener('dblclick', function () { chart.reset(); });
  };

  // A chart as wide in its own units as it is on the screen, from 480 to
  // 960: on a phone its text stays readable instead of shrinking with a
  // 960-unit drawing.
  function Chart(data, id, width) {
    this.id = id;
    this.width = Math.round(Math.max(480, Math.min(960, width || 960)));
    this.height = Math.round(this.width * 0.44);
    this.root = html('div', 'chart');
    var tools = html('div', 'tools', this.root);
    var reset = html('button', 'reset', tools, 'Reset');
    reset.type = 'button';
    tools.appendChild(document.createTextNode(' wheel: zoom · shift + wheel: zoom y · drag: pan · double-click: reset · legend: show or hide a trace'));
    var self = this;
    reset.addEventListener('click', function () { self.reset(); });
    this.panels = data.panels.map(function (p, i) { return new Panel(self, p, data.xs, i); });
    this.full = this.panels[0].full.x.slice();
    this.panels.forEach(function (p) {
      self.full[0] = Math.min(self.full[0], p.full.x[0]);
      self.full[1] = Math.max(self.full[1], p.full.x[1]);
    });
    this.x = this.full.slice();
    this.draw();
  }
  Chart.prototype.draw = function () { this.panels.forEach(function (p) { p.draw(); }); };
  Chart.prototype.reset = function () {
    this.x = this.full.slice();
    this.panels.forEach(function (p) { p.yAuto = true; });
    this.draw();
  };

  // A gzip member inlined as Base64, inflated by the browser.
  function inflated(script) {
    var bytes = Uint8Array.from(atob(script.textContent.trim()), function (c) { return c.charCodeAt(0); });
    return new Response(new Blob([bytes]).stream().pipeThrough(new DecompressionStream('gzip')));
  }

  // The curves beside a picture: their JSON.
  function curves(script) {
    return inflated(script).text().then(JSON.parse);
  }

  // Every picture stored deflated (the figures with curves) as an image
  // before its member; without DecompressionStream, the file beside the
  // page. The images exist when this returns, their pictures when the
  // promise settles.
  function pictures() {
    var stored = document.querySelectorAll('script.picture');
    return Promise.all(Array.prototype.map.call(stored, function (script) {
      var img = document.createElement('img');
      img.alt = script.getAttribute('data-alt');
      script.parentNode.insertBefore(img, script);
      var shown = typeof DecompressionStream === 'undefined'
        ? Promise.resolve(script.getAttribute('data-file'))
        : inflated(script).text().then(function (svg) {
          return URL.createObjectURL(new Blob([svg], { type: 'image/svg+xml' }));
        });
      return shown.then(function (url) {
        img.src = url;
        return img.decode();
      }).catch(function () { /* the figures check reports it */ });
    }));
  }

  function interactive() {
    var figures = document.querySelectorAll('figure'), made = 0, failed = [], pending = [];
    if (typeof DecompressionStream === 'undefined') {
      document.body.setAttribute('data-charts', 'none: this browser cannot inflate the curves; the pictures stay');
      return;
    }
    Array.prototype.forEach.call(figures, function (f, i) {
      var data = f.querySelector('script.chart-data'), img = f.querySelector('img');
      if (!data || !img) return;
      pending.push(curves(data).then(function (spec) {
        var chart = new Chart(spec, i, f.clientWidth);
        f.insertBefore(chart.root, img);
        img.hidden = true;
        made++;
      }).catch(function (err) { failed.push(f.id + ': ' + err.message); }));
    });
    Promise.all(pending).then(function () {
      document.body.setAttribute('data-charts', failed.length ? 'failed ' + failed.join('; ') : 'ok ' + made);
      // The charts moved what was below them: the figure or section a
      // link pointed at goes back to the top of the window.
      var target = location.hash && document.getElementById(decodeURIComponent(location.hash.slice(1)));
      if (target) target.scrollIntoView();
    });
  }

  // The figures check: every picture decoded with a size, else the count.
  function check() {
    var imgs = document.images, broken = [];
    for (var i = 0; i < imgs.length; i++) {
      if (!imgs[i].complete || imgs[i].naturalWidth === 0) broken.push(imgs[i].alt);
    }
    document.body.setAttribute('data-figures', broken.length
      ? 'broken ' + broken.length + ' of ' + imgs.length + ': ' + broken.join('; ')
      : 'ok ' + imgs.length);
  }

  var drawn = pictures();
  interactive();
  window.addEventListener('load', function () { drawn.then(check); });
})();
